// The same build script as the library's: the git commit of the source (`ILG_GIT_COMMIT`) and,
// with the `stack` feature, where `scripts/setup-stack` put MuJoCo (rpath and ILG_STACK_LIB_DIR).
include!("../ilg/build.rs");
