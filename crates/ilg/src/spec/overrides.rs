//! `--set section.key=value`: the one override mechanism for every settings section (the task
//! file's `planner` and `learner`, the baselines' `bc` and `hrm`). The value is TOML (a bare word
//! is taken as a string: `learner.precision=bf16`); an unknown key is an error that lists the
//! section's keys.

use serde::Serialize;
use serde::de::DeserializeOwned;

/// Why an override could not be applied. Every message starts with `--set TEXT:`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OverrideError {
    /// Not `section.key=value`.
    #[error("--set {text}: expected section.key=value, e.g. planner.interval_length=20000")]
    Syntax {
        /// The override as given.
        text: String,
    },
    /// A section these settings do not have.
    #[error("--set {text}: these settings are {known}")]
    UnknownSection {
        /// The override as given.
        text: String,
        /// The sections that exist, as `section.<key>` patterns.
        known: String,
    },
    /// A key the section does not have.
    #[error("--set {text}: unknown key {section}.{key}; known: {known}")]
    UnknownKey {
        /// The override as given.
        text: String,
        /// The section.
        section: String,
        /// The key.
        key: String,
        /// The section's keys, comma-separated.
        known: String,
    },
    /// The value does not fit the key, or is out of range.
    #[error("--set {text}: {reason}")]
    Invalid {
        /// The override as given.
        text: String,
        /// What is wrong.
        reason: String,
    },
}

/// One parsed override.
#[derive(Debug, Clone, PartialEq)]
pub struct Override {
    /// The text as given.
    pub text: String,
    /// The section (before the first dot).
    pub section: String,
    /// The key.
    pub key: String,
    /// The value.
    pub value: toml::Value,
}

impl Override {
    /// Parses `section.key=value`.
    pub fn parse(text: &str) -> Result<Override, OverrideError> {
        let syntax = || OverrideError::Syntax {
            text: text.to_string(),
        };
        let (lhs, value) = text.split_once('=').ok_or_else(syntax)?;
        let (section, key) = lhs.trim().split_once('.').ok_or_else(syntax)?;
        let (section, key) = (section.trim(), key.trim());
        if section.is_empty() || key.is_empty() {
            return Err(syntax());
        }
        let value = value.trim();
        let parsed = match toml::from_str::<toml::Table>(&format!("v = {value}")) {
            Ok(mut t) => t.remove("v").expect("invariant: the key was just written"),
            Err(_) => toml::Value::String(value.to_string()),
        };
        let o = Override {
            text: text.to_string(),
            section: section.to_string(),
            key: key.to_string(),
            value: parsed,
        };
        // A whole number TOML cannot hold: the same limit a task file has, said the same way.
        let digits = value.trim_start_matches(['+', '-']).replace('_', "");
        if matches!(o.value, toml::Value::String(_))
            && !digits.is_empty()
            && digits.bytes().all(|b| b.is_ascii_digit())
        {
            return Err(o.invalid(format!(
                "`{key}` must be at most {} in absolute value, got {value}",
                i64::MAX
            )));
        }
        Ok(o)
    }

    /// Sets this override's key in `cfg`, the settings of its section.
    pub fn set<T: Serialize + DeserializeOwned>(&self, cfg: &mut T) -> Result<(), OverrideError> {
        let mut table = toml::Table::try_from(&*cfg).expect("invariant: plain data serialises");
        if !table.contains_key(&self.key) {
            return Err(OverrideError::UnknownKey {
                text: self.text.clone(),
                section: self.section.clone(),
                key: self.key.clone(),
                known: table
                    .keys()
                    .map(String::as_str)
                    .collect::<Vec<_>>()
                    .join(", "),
            });
        }
        table.insert(self.key.clone(), self.value.clone());
        *cfg = table
            .try_into()
            .map_err(|e: toml::de::Error| self.invalid(e.message().trim()))?;
        Ok(())
    }

    /// An `Invalid` error of this override.
    pub fn invalid(&self, reason: impl Into<String>) -> OverrideError {
        OverrideError::Invalid {
            text: self.text.clone(),
            reason: reason.into(),
        }
    }
}

/// Applies `text` to the settings `cfg` of the one section `section` (e.g. `bc.hidden=256`).
pub fn apply<T: Serialize + DeserializeOwned>(
    cfg: &mut T,
    section: &str,
    text: &str,
) -> Result<(), OverrideError> {
    let o = Override::parse(text)?;
    if o.section != section {
        return Err(OverrideError::UnknownSection {
            text: text.to_string(),
            known: format!("{section}.<key>"),
        });
    }
    o.set(cfg)
}

/// `section.key=value` for every setting of `actual` that differs from `defaults`.
pub fn changed_settings<T: Serialize>(section: &str, defaults: &T, actual: &T) -> String {
    let table = |t: &T| toml::Table::try_from(t).expect("invariant: plain data serialises");
    let (a, b) = (table(defaults), table(actual));
    b.iter()
        .filter(|(k, v)| a.get(*k) != Some(v))
        .map(|(k, v)| format!("{section}.{k}={v}"))
        .collect::<Vec<_>>()
        .join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learn::config::RceConfig;

    #[test]
    fn one_rule_for_every_section() {
        let mut c = RceConfig::default();
        apply(&mut c, "learner", "learner.hidden=64").unwrap();
        assert_eq!(c.hidden, 64);
        // A bare word is a string.
        apply(&mut c, "learner", "learner.q_combinator=min").unwrap();
        let e = apply(&mut c, "learner", "learner.hiden=64").unwrap_err();
        let e = e.to_string();
        assert!(
            e.contains("unknown key learner.hiden; known: ") && e.contains(" hidden,"),
            "{e}"
        );
        let e = apply(&mut c, "learner", "bc.hidden=64").unwrap_err();
        assert!(
            e.to_string().contains("these settings are learner.<key>"),
            "{e}"
        );
        let e = apply(&mut c, "learner", "learner.hidden=\"wide\"").unwrap_err();
        assert!(matches!(e, OverrideError::Invalid { .. }), "{e}");
        assert!(matches!(
            Override::parse("hidden=3"),
            Err(OverrideError::Syntax { .. })
        ));
        assert_eq!(
            changed_settings("learner", &RceConfig::default(), &c),
            "learner.hidden=64 learner.q_combinator=\"min\""
        );
    }
}
