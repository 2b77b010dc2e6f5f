// The same build script as the library's, for its MuJoCo part: with the `stack` feature, bake in
// where `scripts/setup-stack` put MuJoCo (rpath and ILG_STACK_LIB_DIR). The git commit it bakes
// into the library only (`ilg::build()`).
include!("../ilg/build.rs");
