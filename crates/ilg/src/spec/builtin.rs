//! The paper's nine tasks, compiled in, so `ilg train diagonal-maze-3x3` works from anywhere.
//! The files in `tasks/` are the originals users copy to make a task of their own.

/// (name, file text) of every built-in task, in the paper's order.
pub const BUILTIN: &[(&str, &str)] = &[
    (
        "diagonal-maze-3x3",
        include_str!("../../../../tasks/diagonal-maze-3x3.toml"),
    ),
    (
        "diagonal-maze-5x5",
        include_str!("../../../../tasks/diagonal-maze-5x5.toml"),
    ),
    (
        "diagonal-maze-7x7",
        include_str!("../../../../tasks/diagonal-maze-7x7.toml"),
    ),
    (
        "diagonal-maze-7x7-coarse",
        include_str!("../../../../tasks/diagonal-maze-7x7-coarse.toml"),
    ),
    (
        "maze4x4-fine",
        include_str!("../../../../tasks/maze4x4-fine.toml"),
    ),
    (
        "maze4x4-coarse",
        include_str!("../../../../tasks/maze4x4-coarse.toml"),
    ),
    ("stack-ab", include_str!("../../../../tasks/stack-ab.toml")),
    (
        "stack-ba-outwardview",
        include_str!("../../../../tasks/stack-ba-outwardview.toml"),
    ),
    (
        "stack-choice-outwardview",
        include_str!("../../../../tasks/stack-choice-outwardview.toml"),
    ),
];

/// The text of the built-in task called `name` (case-insensitive; the paper's spelling such as
/// "DiagonalMaze3x3" also works).
pub fn builtin(name: &str) -> Option<(&'static str, &'static str)> {
    let want = squash(name);
    BUILTIN
        .iter()
        .find(|(n, _)| squash(n) == want)
        .map(|&(n, s)| (n, s))
}

fn squash(s: &str) -> String {
    s.chars()
        .filter(|c| c.is_ascii_alphanumeric())
        .map(|c| c.to_ascii_lowercase())
        .collect()
}
