//! The sweep's grid: parsing `--grid KEY=V1,V2,..` specs into axes of choices, and the cells
//! (one grid point x one seed) with stable, filesystem-safe names such as `env=A3__seed=2`.
//!
//! An axis is one of:
//! - `KEY=V1,V2` with `KEY` a config key (anything `--set` accepts): each value is `--set KEY=V`;
//!   the label is the value. Commas inside `[..]`, `{..}` or quotes do not split.
//! - `env=FILE1,FILE2`: each value is an env fragment (like `--env FILE`), layered after the base
//!   `--env` files; the label is the file stem (`configs/lidar/A3.toml` -> `A3`).
//! - `config=FILE1,FILE2`: each value is a run config file (like `--config FILE`), layered after
//!   the base `--config` files; the label is the file stem.
//! - `actors=1,2`: the number of actor processes of a cell (overrides `--actors`).
//! - `NAME=LABEL{A;B;..},LABEL{..}`: named bundles; each `A` is `actors=N`, `env=FILE`,
//!   `config=FILE` or `KEY=VALUE` (a config override). `NAME` is any word (it is not a config
//!   key); the label is `LABEL`.

use std::path::PathBuf;

/// A `--grid` spec that cannot be a sweep axis, named in the message.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum GridError {
    /// No `=` between key and values.
    #[error("--grid {spec:?}: expected KEY=V1,V2,.. (no '=')")]
    NoEquals {
        /// The spec as given.
        spec: String,
    },
    /// The key is empty or not a dotted word.
    #[error("--grid {spec:?}: invalid key {key:?}")]
    BadKey {
        /// The spec as given.
        spec: String,
        /// The key.
        key: String,
    },
    /// No values, or an empty one (`a,,b`).
    #[error("--grid {spec:?}: empty value list or empty value (expected KEY=V1,V2,..)")]
    EmptyValue {
        /// The spec as given.
        spec: String,
    },
    /// A value given twice, or two values with the same label.
    #[error("--grid {spec:?}: label {label:?} appears twice (labels name the cells)")]
    DuplicateLabel {
        /// The spec as given.
        spec: String,
        /// The repeated label.
        label: String,
    },
    /// The same key on two axes.
    #[error("--grid {key}: the key is given by two --grid specs; list all its values in one")]
    DuplicateKey {
        /// The key.
        key: String,
    },
    /// A bad value (actors not a positive number, a bundle item without '=', ...).
    #[error("--grid {spec:?}: value {value:?}: {reason}")]
    BadValue {
        /// The spec as given.
        spec: String,
        /// The value.
        value: String,
        /// Why.
        reason: String,
    },
}

/// One thing a grid value does to a cell.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum Assign {
    /// `--set KEY=VALUE`.
    Set(String),
    /// `--env FILE`.
    Env(PathBuf),
    /// `--config FILE`.
    Config(PathBuf),
    /// Actor processes of the cell.
    Actors(u32),
}

/// One value of an axis: its label (in cell names and tables) and what it does.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Choice {
    /// Label, e.g. `A3`, `0.001`, `paper-loop`.
    pub(crate) label: String,
    /// The raw value as given.
    pub(crate) raw: String,
    /// What it does.
    pub(crate) assigns: Vec<Assign>,
}

/// One `--grid` spec.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Axis {
    /// The spec as given (for messages).
    pub(crate) spec: String,
    /// The key (`env`, `learner.dqn.lr`, a bundle name).
    pub(crate) key: String,
    /// Its values, in order.
    pub(crate) choices: Vec<Choice>,
}

/// Splits `s` at commas (or `sep`) that are outside brackets, braces and quotes.
fn split_top(s: &str, sep: char) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let (mut depth, mut quote) = (0i32, None::<char>);
    for c in s.chars() {
        match (quote, c) {
            (Some(q), c) if c == q => quote = None,
            (Some(_), _) => {}
            (None, '"' | '\'') => quote = Some(c),
            (None, '[' | '{' | '(') => depth += 1,
            (None, ']' | '}' | ')') => depth -= 1,
            (None, c) if c == sep && depth == 0 => {
                out.push(std::mem::take(&mut cur));
                continue;
            }
            _ => {}
        }
        cur.push(c);
    }
    out.push(cur);
    out
}

fn valid_key(k: &str) -> bool {
    !k.is_empty()
        && k.split('.').all(|p| {
            !p.is_empty()
                && p.chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        })
}

/// The file stem of a path value (its label).
fn stem(p: &str) -> String {
    std::path::Path::new(p)
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_else(|| p.to_string())
}

/// Parses one `key=value` item (of a plain axis, or inside a bundle).
fn assign(spec: &str, key: &str, value: &str) -> Result<Assign, GridError> {
    let bad = |reason: &str| GridError::BadValue {
        spec: spec.into(),
        value: value.into(),
        reason: reason.into(),
    };
    Ok(match key {
        "env" => Assign::Env(PathBuf::from(value)),
        "config" => Assign::Config(PathBuf::from(value)),
        "actors" => match value.trim().parse::<u32>() {
            Ok(n) if n > 0 => Assign::Actors(n),
            _ => return Err(bad("actors must be a whole number > 0")),
        },
        "run.seed" => return Err(bad("run.seed is set per cell by --seeds/--seed-base")),
        k if valid_key(k) => Assign::Set(format!("{k}={value}")),
        _ => {
            return Err(GridError::BadKey {
                spec: spec.into(),
                key: key.into(),
            })
        }
    })
}

/// A bundle value `LABEL{A;B}`, if `v` is one: its label and items.
fn bundle(v: &str) -> Option<(&str, &str)> {
    let open = v.find('{')?;
    let label = &v[..open];
    let inner = v[open + 1..].strip_suffix('}')?;
    (!label.is_empty()
        && label
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '+' | '-')))
    .then_some((label, inner))
}

/// Parses a `--grid` spec (see the module doc).
pub(crate) fn parse_axis(spec: &str) -> Result<Axis, GridError> {
    let (key, values) = spec
        .split_once('=')
        .ok_or_else(|| GridError::NoEquals { spec: spec.into() })?;
    let key = key.trim();
    if !valid_key(key) {
        return Err(GridError::BadKey {
            spec: spec.into(),
            key: key.into(),
        });
    }
    let raw: Vec<String> = split_top(values, ',')
        .into_iter()
        .map(|v| v.trim().to_string())
        .collect();
    if raw.iter().any(String::is_empty) {
        return Err(GridError::EmptyValue { spec: spec.into() });
    }
    let bundles = raw.iter().filter(|v| bundle(v).is_some()).count();
    if bundles > 0 && bundles < raw.len() {
        return Err(GridError::BadValue {
            spec: spec.into(),
            value: raw
                .iter()
                .find(|v| bundle(v).is_none())
                .cloned()
                .unwrap_or_default(),
            reason: "mixes LABEL{..} bundles with plain values".into(),
        });
    }
    let mut choices: Vec<Choice> = Vec::new();
    for v in raw {
        let choice = if let Some((label, inner)) = bundle(&v) {
            let mut assigns = Vec::new();
            for item in split_top(inner, ';') {
                let item = item.trim();
                if item.is_empty() {
                    continue;
                }
                let (k, val) = item.split_once('=').ok_or_else(|| GridError::BadValue {
                    spec: spec.into(),
                    value: v.clone(),
                    reason: format!("bundle item {item:?} is not KEY=VALUE"),
                })?;
                assigns.push(assign(spec, k.trim(), val.trim())?);
            }
            Choice {
                label: label.into(),
                raw: v.clone(),
                assigns,
            }
        } else {
            let a = assign(spec, key, &v)?;
            let label = match &a {
                Assign::Env(_) | Assign::Config(_) => stem(&v),
                _ => v.clone(),
            };
            Choice {
                label,
                raw: v.clone(),
                assigns: vec![a],
            }
        };
        if choices.iter().any(|c| c.label == choice.label) {
            return Err(GridError::DuplicateLabel {
                spec: spec.into(),
                label: choice.label,
            });
        }
        choices.push(choice);
    }
    Ok(Axis {
        spec: spec.into(),
        key: key.into(),
        choices,
    })
}

/// Parses every spec and checks that no key is given twice.
pub(crate) fn parse_grid(specs: &[String]) -> Result<Vec<Axis>, GridError> {
    let mut axes: Vec<Axis> = Vec::new();
    for s in specs {
        let a = parse_axis(s)?;
        if axes.iter().any(|b| b.key == a.key) {
            return Err(GridError::DuplicateKey { key: a.key });
        }
        axes.push(a);
    }
    Ok(axes)
}

/// Keeps `[A-Za-z0-9._+-]`, turns anything else into `_` (so a name is one path component).
pub(crate) fn safe(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '+' | '-') {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// Every grid point: the index of the choice on each axis, the first axis slowest. No axes give
/// one point.
pub(crate) fn points(axes: &[Axis]) -> Vec<Vec<usize>> {
    let mut out = vec![Vec::new()];
    for a in axes {
        out = out
            .into_iter()
            .flat_map(|p| {
                (0..a.choices.len()).map(move |i| {
                    let mut q = p.clone();
                    q.push(i);
                    q
                })
            })
            .collect();
    }
    out
}

/// The name of a grid point: `key=label` per axis joined by `__` (`base` without axes),
/// filesystem-safe.
pub(crate) fn point_name(axes: &[Axis], point: &[usize]) -> String {
    if axes.is_empty() {
        return "base".into();
    }
    axes.iter()
        .zip(point)
        .map(|(a, &i)| format!("{}={}", safe(&a.key), safe(&a.choices[i].label)))
        .collect::<Vec<_>>()
        .join("__")
}

/// The label of a grid point in tables and figures: the choices' labels joined by spaces.
pub(crate) fn point_label(axes: &[Axis], point: &[usize]) -> String {
    if axes.is_empty() {
        return "base".into();
    }
    axes.iter()
        .zip(point)
        .map(|(a, &i)| a.choices[i].label.clone())
        .collect::<Vec<_>>()
        .join(" ")
}

/// The cell name of a grid point and a seed: `<point>__seed=<seed>`.
pub(crate) fn cell_name(point_name: &str, seed: u64) -> String {
    format!("{point_name}__seed={seed}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plain_file_and_bundle_axes_parse_with_labels() {
        let a = parse_axis("learner.network.hidden=[32, 32],[64,64]").unwrap();
        assert_eq!(a.choices.len(), 2);
        assert_eq!(
            a.choices[0].assigns,
            vec![Assign::Set("learner.network.hidden=[32, 32]".into())]
        );
        let e = parse_axis("env=configs/lidar/A1.toml,configs/lidar/B4.toml").unwrap();
        let labels: Vec<&str> = e.choices.iter().map(|c| c.label.as_str()).collect();
        assert_eq!(labels, ["A1", "B4"]);
        assert_eq!(
            e.choices[1].assigns,
            vec![Assign::Env("configs/lidar/B4.toml".into())]
        );
        let b = parse_axis(
            "variant=loop{actors=1;actor.num_envs=1},fleet{},sparse{env.reward.distance_gain=0.0}",
        )
        .unwrap();
        assert_eq!(b.choices[0].label, "loop");
        assert_eq!(
            b.choices[0].assigns,
            vec![Assign::Actors(1), Assign::Set("actor.num_envs=1".into())]
        );
        assert!(b.choices[1].assigns.is_empty());
        let p = points(&[a.clone(), e.clone()]);
        assert_eq!(p, vec![vec![0, 0], vec![0, 1], vec![1, 0], vec![1, 1]]);
        assert_eq!(
            point_name(&[a, e], &[0, 1]),
            "learner.network.hidden=_32__32___env=B4"
        );
        assert_eq!(cell_name("env=A3", 2), "env=A3__seed=2");
    }

    #[test]
    fn bad_specs_name_the_problem() {
        assert!(matches!(parse_axis("lr"), Err(GridError::NoEquals { .. })));
        assert!(matches!(parse_axis("=1,2"), Err(GridError::BadKey { .. })));
        assert!(matches!(parse_axis("a b=1"), Err(GridError::BadKey { .. })));
        assert!(matches!(
            parse_axis("lr="),
            Err(GridError::EmptyValue { .. })
        ));
        assert!(matches!(
            parse_axis("lr=1,,2"),
            Err(GridError::EmptyValue { .. })
        ));
        assert!(matches!(
            parse_axis("lr=1,1"),
            Err(GridError::DuplicateLabel { .. })
        ));
        assert!(matches!(
            parse_axis("actors=0"),
            Err(GridError::BadValue { .. })
        ));
        assert!(matches!(
            parse_axis("run.seed=1,2"),
            Err(GridError::BadValue { .. })
        ));
        assert!(matches!(
            parse_axis("v=a{x},b{}"),
            Err(GridError::BadValue { .. })
        ));
        let e = parse_grid(&["lr=1".into(), "lr=2".into()]).unwrap_err();
        assert!(e.to_string().contains("lr"), "{e}");
        assert!(parse_axis("lr=")
            .unwrap_err()
            .to_string()
            .contains("\"lr=\""));
    }
}
