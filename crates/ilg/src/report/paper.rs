//! The paper's reported success rates (Tables 1, 2 and 4; mean of 5 seeds, 1000-rollout
//! evaluations, `../shared/reference/baselines-and-results.md`), so that `ilg table` can put
//! each configuration beside the number it reproduces. These are published figures, not
//! measurements of this project.

/// Table 1: (task, [ILG-Learn, RCE 100 examples, RCE 1000 examples, BC (MLP) 100 demos,
/// BC (Diffusion Policy) 1000 demos, HRM]).
const TABLE1: &[(&str, [f64; 6])] = &[
    ("StackAB", [0.975, 0.050, 0.392, 0.059, 0.28, 0.005]),
    ("DiagonalMaze3x3", [1.00, 0.00, 0.600, 0.991, 0.91, 1.00]),
    ("DiagonalMaze5x5", [1.00, 0.00, 0.200, 0.989, 0.68, 0.00]),
    ("DiagonalMaze7x7", [0.995, 0.00, 0.00, 0.476, 0.689, 0.00]),
    (
        "DiagonalMaze7x7-Coarse",
        [0.00, 0.00, 0.00, 0.476, 0.689, 0.00],
    ),
];

/// Table 2: ILG-Learn on the multi-path ILGs.
const TABLE2: &[(&str, f64)] = &[
    ("StackChoice-Outwardview", 0.952),
    ("StackBA-Outwardview", 0.147),
    ("Maze4x4-Fine", 1.00),
    ("Maze4x4-Coarse", 0.800),
];

/// Table 4, ILG-Learn: (task, illustrations per landmark, success).
const TABLE4_ILG: &[(&str, usize, f64)] = &[
    ("StackAB", 1, 0.00),
    ("StackAB", 10, 0.975),
    ("StackAB", 50, 0.752),
    ("StackAB", 100, 0.863),
    ("DiagonalMaze3x3", 1, 1.00),
    ("DiagonalMaze3x3", 10, 1.00),
    ("DiagonalMaze5x5", 1, 0.991),
    ("DiagonalMaze5x5", 10, 1.00),
    ("DiagonalMaze7x7", 1, 0.200),
    ("DiagonalMaze7x7", 10, 0.995),
];

/// Table 4, BC (MLP): (task, demonstrations, success). Its 100-demonstration values for
/// 7x7 (0.689) differ from Table 1's (0.476); Table 1's are used for 100.
const TABLE4_BC: &[(&str, usize, f64)] = &[
    ("StackAB", 1, 0.00),
    ("StackAB", 10, 0.005),
    ("DiagonalMaze3x3", 1, 0.062),
    ("DiagonalMaze3x3", 10, 0.990),
    ("DiagonalMaze5x5", 1, 0.004),
    ("DiagonalMaze5x5", 10, 0.826),
    ("DiagonalMaze7x7", 1, 0.00),
    ("DiagonalMaze7x7", 10, 0.476),
];

/// The setting `key=value` in a space-separated override list, last one winning.
fn setting<'a>(config: &'a str, key: &str) -> Option<&'a str> {
    config
        .split_whitespace()
        .filter_map(|kv| kv.split_once('='))
        .filter(|(k, _)| *k == key)
        .map(|(_, v)| v)
        .next_back()
}

/// The paper's success for a configuration as `ilg table` names it (task, method, settings),
/// if the paper reports one. ILG-Learn runs match at the paper's 10 illustrations (or the
/// Table 4 count they set); other settings (width, intervals) are taken as the method's.
pub fn reported(task: &str, method: &str, config: &str) -> Option<f64> {
    let t1 = |k: usize| TABLE1.iter().find(|(t, _)| *t == task).map(|(_, v)| v[k]);
    if method == "ILG-Learn" {
        let n: usize =
            setting(config, "planner.illustration_count").map_or(Some(10), |v| v.parse().ok())?;
        if n != 10 {
            return TABLE4_ILG
                .iter()
                .find(|(t, k, _)| *t == task && *k == n)
                .map(|e| e.2);
        }
        return t1(0).or_else(|| TABLE2.iter().find(|(t, _)| *t == task).map(|e| e.1));
    }
    if method == "HRM" {
        return t1(5);
    }
    // The paper's RCE baseline is the plain one (no teacher, the budget spent): `ilg table`'s
    // "RCE, N examples". The variant estimated with queries ("RCE end to end, N examples,
    // estimated with queries") is not what the paper ran, so it gets no paper figure.
    if let Some(rest) = method.strip_prefix("RCE, ") {
        return match rest {
            "100 examples" => t1(1),
            "1000 examples" => t1(2),
            _ => None,
        };
    }
    if let Some(rest) = method.strip_prefix("BC (MLP), ") {
        let n: usize = rest.strip_suffix(" demos")?.parse().ok()?;
        if n == 100 {
            return t1(3);
        }
        return TABLE4_BC
            .iter()
            .find(|(t, k, _)| *t == task && *k == n)
            .map(|e| e.2);
    }
    // Diffusion Policy: the paper trained on 1000 demonstrations only.
    if method == "BC (DiffP), 1000 demos" {
        return t1(4);
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn configurations_find_the_papers_numbers() {
        // RCE's method names as `ilg table` writes them.
        let rce = crate::run::rce_method;
        assert_eq!(
            reported("DiagonalMaze3x3", "BC (DiffP), 1000 demos", "profile cpu"),
            Some(0.91)
        );
        assert_eq!(
            reported("StackAB", "BC (DiffP), 1000 demos", ""),
            Some(0.28)
        );
        assert_eq!(reported("StackAB", "BC (DiffP), 100 demos", ""), None);
        assert_eq!(
            reported("DiagonalMaze7x7", "ILG-Learn", "learner.hidden=64"),
            Some(0.995)
        );
        assert_eq!(reported("Maze4x4-Coarse", "ILG-Learn", ""), Some(0.800));
        assert_eq!(
            reported(
                "DiagonalMaze7x7",
                "ILG-Learn",
                "planner.illustration_count=1"
            ),
            Some(0.200)
        );
        assert_eq!(
            reported(
                "DiagonalMaze3x3",
                "ILG-Learn",
                "planner.illustration_count=7"
            ),
            None
        );
        assert_eq!(
            reported("DiagonalMaze3x3", &rce(1000, false), "learner.hidden=64"),
            Some(0.600)
        );
        assert_eq!(
            reported("DiagonalMaze5x5", &rce(100, false), ""),
            Some(0.00)
        );
        assert_eq!(reported("StackAB", &rce(1000, false), ""), Some(0.392));
        assert_eq!(reported("DiagonalMaze3x3", &rce(1000, true), ""), None);
        assert_eq!(
            reported("DiagonalMaze5x5", "BC (MLP), 100 demos", ""),
            Some(0.989)
        );
        assert_eq!(
            reported("DiagonalMaze5x5", "BC (MLP), 10 demos", ""),
            Some(0.826)
        );
        assert_eq!(
            reported("DiagonalMaze3x3", "HRM", "hrm.hidden=64"),
            Some(1.00)
        );
        assert_eq!(reported("TwoRooms", "ILG-Learn", ""), None);
    }
}
