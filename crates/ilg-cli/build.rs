// The same build script as the library's: with the `stack` feature, bake in where
// `scripts/setup-stack` put MuJoCo (rpath and ILG_STACK_LIB_DIR).
include!("../ilg/build.rs");
