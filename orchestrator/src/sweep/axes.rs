//! The axes of a sweep (`--vary FIELD=V1,V2,...`, the `--latency`, `--loss` and `--seeds`
//! shorthands) and their grid: the product of the axes, except those paired by `--zip`.

use crate::process::Hosting;
use crate::record::sweep_point::Cell;
use crate::scenario::Dur;
use crate::scenario::overrides::{FieldPath, parse_value};

/// The run options an axis may vary, beside the scenario's fields.
pub const RUN_OPTIONS: [&str; 6] = [
    "latency",
    "loss",
    "jitter",
    "stale",
    "seed",
    "agents-per-process",
];

/// What one axis varies, and its values.
#[derive(Debug, Clone)]
pub enum Values {
    /// A scenario field, each value as TOML reads it.
    Field(FieldPath, Vec<toml::Value>),
    /// `latency`: every follower link's fixed delay.
    Latency(Vec<Dur>),
    /// `jitter`: every link's jitter scale.
    Jitter(Vec<Dur>),
    /// `loss`: every link's Bernoulli loss probability.
    Loss(Vec<f64>),
    /// `stale`: every follower's stale policy.
    Stale(Vec<String>),
    /// `seed`: the run's seed.
    Seed(Vec<u64>),
    /// `agents-per-process`: robots per agent process of a multi-process run.
    Hosting(Vec<Hosting>),
}

/// One axis: its name as given (`gains.unified.c1`, `latency`) and its values.
#[derive(Debug, Clone)]
pub struct Axis {
    /// The field or run option.
    pub name: String,
    /// The values, in the order given.
    pub values: Values,
    /// The values as typed, for run folder names and messages.
    pub texts: Vec<String>,
}

impl Axis {
    /// Number of values.
    pub fn len(&self) -> usize {
        self.texts.len()
    }

    /// Parses `FIELD=V1,V2,...` of `--vary`.
    pub fn parse_vary(s: &str) -> Result<Self, String> {
        let (name, list) = s.split_once('=').ok_or_else(|| {
            format!("--vary {s}: expected FIELD=V1,V2,... (like gains.unified.c1=0.5,1,2)")
        })?;
        let name = name.trim();
        Self::parse(name, list).map_err(|e| format!("--vary {name}: {e}"))
    }

    /// The axis `name` with the comma-separated values of `list`.
    pub fn parse(name: &str, list: &str) -> Result<Self, String> {
        let texts = split_list(list);
        if texts.iter().any(String::is_empty) {
            return Err(format!("an empty value in {list:?}"));
        }
        let values = match name {
            "latency" | "jitter" => {
                let durs = Dur::parse_list(list)?;
                if let Some(d) = durs.iter().find(|d| d.value() < 0.0) {
                    return Err(format!("{d} is not a duration >= 0"));
                }
                if name == "latency" {
                    Values::Latency(durs)
                } else {
                    Values::Jitter(durs)
                }
            }
            "loss" => Values::Loss(
                texts
                    .iter()
                    .map(|t| match t.parse::<f64>() {
                        Ok(p) if (0.0..=1.0).contains(&p) => Ok(p),
                        _ => Err(format!("{t} is not a probability in [0, 1]")),
                    })
                    .collect::<Result<_, _>>()?,
            ),
            "stale" => Values::Stale(texts.clone()),
            "seed" => Values::Seed(seeds(&texts)?),
            "agents-per-process" => {
                Values::Hosting(texts.iter().map(|t| t.parse()).collect::<Result<_, _>>()?)
            }
            field => Values::Field(
                FieldPath::parse(field).map_err(|e| e.to_string())?,
                texts.iter().map(|t| parse_value(t)).collect(),
            ),
        };
        // A seed range expands; a duration is named in its own unit (`0,20ms` is 0ms, 20ms).
        let texts = match &values {
            Values::Seed(s) => s.iter().map(u64::to_string).collect(),
            Values::Latency(d) | Values::Jitter(d) => d.iter().map(|d| dur_text(*d)).collect(),
            _ => texts,
        };
        Ok(Self {
            name: name.to_owned(),
            values,
            texts,
        })
    }

    /// The table column of this axis: its name (`latency_ms`, `jitter_ms` for durations) and
    /// each value typed (see [`Cell`]); `dt` turns durations in steps into milliseconds.
    pub fn column(&self) -> String {
        match self.values {
            Values::Latency(_) => "latency_ms".into(),
            Values::Jitter(_) => "jitter_ms".into(),
            _ => self.name.clone(),
        }
    }

    /// Value `i` as a typed cell of the table.
    pub fn cell(&self, i: usize, dt: f64) -> Cell {
        let ms = |d: &Dur| d.millis().unwrap_or(d.steps(dt) * dt * 1e3);
        match &self.values {
            Values::Latency(v) | Values::Jitter(v) => Cell::Float(ms(&v[i])),
            Values::Loss(v) => Cell::Float(v[i]),
            Values::Seed(v) => Cell::Int(v[i] as i64),
            Values::Stale(_) | Values::Hosting(_) => Cell::Text(self.texts[i].clone()),
            Values::Field(_, v) => {
                let all = |f: fn(&toml::Value) -> bool| v.iter().all(f);
                match &v[i] {
                    toml::Value::Integer(n) if all(toml::Value::is_integer) => Cell::Int(*n),
                    toml::Value::Integer(n) if all(is_number) => Cell::Float(*n as f64),
                    toml::Value::Float(x) if all(is_number) => Cell::Float(*x),
                    toml::Value::Boolean(b) if all(toml::Value::is_bool) => Cell::Bool(*b),
                    toml::Value::String(s) => Cell::Text(s.clone()),
                    other => Cell::Text(other.to_string()),
                }
            }
        }
    }
}

/// A duration as `--latency` takes it and as run folders name it: `20ms`, `40 steps`.
pub fn dur_text(d: Dur) -> String {
    d.millis()
        .map_or_else(|| d.to_string(), |ms| format!("{ms}ms"))
}

fn is_number(v: &toml::Value) -> bool {
    v.is_integer() || v.is_float()
}

/// Seeds `0,3,7` or ranges `0..10` (10 excluded), or both.
fn seeds(texts: &[String]) -> Result<Vec<u64>, String> {
    let mut out = Vec::new();
    for t in texts {
        let bad = || format!("{t} is neither a seed >= 0 nor a range A..B");
        if let Some((a, b)) = t.split_once("..") {
            let (a, b): (u64, u64) = (a.parse().map_err(|_| bad())?, b.parse().map_err(|_| bad())?);
            if a >= b {
                return Err(format!("{t}: the range is empty"));
            }
            out.extend(a..b);
        } else {
            out.push(t.parse().map_err(|_| bad())?);
        }
    }
    Ok(out)
}

/// Splits at the commas outside brackets, braces and quotes: `1,[2, 3],"a,b"` is three values.
pub fn split_list(s: &str) -> Vec<String> {
    let (mut out, mut cur, mut depth, mut quote) = (Vec::new(), String::new(), 0i32, None);
    for c in s.chars() {
        match (quote, c) {
            (Some(q), c) if c == q => quote = None,
            (None, '"' | '\'') => quote = Some(c),
            (None, '[' | '{') => depth += 1,
            (None, ']' | '}') => depth -= 1,
            (None, ',') if depth == 0 => {
                out.push(cur.trim().to_owned());
                cur.clear();
                continue;
            }
            _ => {}
        }
        cur.push(c);
    }
    out.push(cur.trim().to_owned());
    out
}

/// The grid: axes, and which of them move together (`--zip`). Point `k` counts in the order of
/// the axes, the last one fastest.
#[derive(Debug, Clone)]
pub struct Grid {
    /// Every axis, in the order given.
    pub axes: Vec<Axis>,
    /// Groups of axes that move together, in the order of their first axis.
    dims: Vec<Vec<usize>>,
}

impl Grid {
    /// The grid of `axes` with the groups of `zips` (each a list of axis names) paired; refused
    /// when an axis is given twice, a zipped name is no axis, or zipped axes differ in length.
    pub fn new(axes: Vec<Axis>, zips: &[Vec<String>]) -> Result<Self, String> {
        for (i, a) in axes.iter().enumerate() {
            if axes[..i].iter().any(|b| b.name == a.name) {
                return Err(format!("the axis {} is given twice", a.name));
            }
        }
        let mut group: Vec<Option<usize>> = vec![None; axes.len()];
        for (z, names) in zips.iter().enumerate() {
            if names.len() < 2 {
                return Err(format!(
                    "--zip {}: name two axes or more, comma separated",
                    names.join(",")
                ));
            }
            let mut len = None;
            for n in names {
                let i = axes.iter().position(|a| a.name == *n).ok_or_else(|| {
                    let have: Vec<&str> = axes.iter().map(|a| a.name.as_str()).collect();
                    format!(
                        "--zip {}: {n} is not an axis of this sweep (axes: {})",
                        names.join(","),
                        have.join(", ")
                    )
                })?;
                if group[i].is_some() {
                    return Err(format!("--zip: the axis {n} is zipped twice"));
                }
                group[i] = Some(z);
                let l = axes[i].len();
                if let Some((first, fl)) = &len {
                    if *fl != l {
                        return Err(format!(
                            "--zip {}: {first} has {fl} values, {n} has {l}: zipped axes pair their values one to one",
                            names.join(",")
                        ));
                    }
                } else {
                    len = Some((n.clone(), l));
                }
            }
        }
        let mut dims: Vec<Vec<usize>> = Vec::new();
        let mut seen = vec![None; zips.len()];
        for (i, g) in group.iter().enumerate() {
            match g {
                None => dims.push(vec![i]),
                Some(z) => {
                    if let Some(d) = seen[*z] {
                        let d: usize = d;
                        dims[d].push(i);
                    } else {
                        seen[*z] = Some(dims.len());
                        dims.push(vec![i]);
                    }
                }
            }
        }
        Ok(Self { axes, dims })
    }

    /// Number of points, `None` past `usize::MAX`.
    pub fn size(&self) -> Option<usize> {
        self.dims
            .iter()
            .try_fold(1usize, |n, d| n.checked_mul(self.axes[d[0]].len()))
    }

    /// The value index of every axis at point `k`.
    pub fn point(&self, mut k: usize) -> Vec<usize> {
        let mut at = vec![0; self.axes.len()];
        for d in self.dims.iter().rev() {
            let n = self.axes[d[0]].len();
            for &a in d {
                at[a] = k % n;
            }
            k /= n;
        }
        at
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn axis(name: &str, list: &str) -> Axis {
        Axis::parse(name, list).unwrap()
    }

    #[test]
    fn lists_split_outside_brackets_and_quotes() {
        assert_eq!(split_list("1, [2, 3],\"a,b\""), ["1", "[2, 3]", "\"a,b\""]);
        assert_eq!(split_list("pi/2,3*pi/4"), ["pi/2", "3*pi/4"]);
    }

    #[test]
    fn the_grid_is_the_product_with_the_last_axis_fastest_and_zipped_axes_paired() {
        let g = Grid::new(
            vec![axis("latency", "0,20,50ms"), axis("seed", "0..2")],
            &[],
        )
        .unwrap();
        assert_eq!(g.size(), Some(6));
        let pts: Vec<Vec<usize>> = (0..6).map(|k| g.point(k)).collect();
        assert_eq!(pts, [[0, 0], [0, 1], [1, 0], [1, 1], [2, 0], [2, 1]]);
        let z = vec![vec!["dt".to_owned(), "duration".to_owned()]];
        let g = Grid::new(
            vec![
                axis("dt", "0.001,0.0005"),
                axis("loss", "0,0.1,0.2"),
                axis("duration", "1,2"),
            ],
            &z,
        )
        .unwrap();
        assert_eq!(g.size(), Some(6));
        assert_eq!(g.point(4), [1, 1, 1]);
        assert_eq!(g.point(2), [0, 2, 0]);
        let e = Grid::new(vec![axis("dt", "1,2"), axis("duration", "1,2,3")], &z).unwrap_err();
        assert!(e.contains("dt has 2 values, duration has 3"), "{e}");
        let e = Grid::new(vec![axis("dt", "1,2")], &z).unwrap_err();
        assert!(e.contains("duration is not an axis"), "{e}");
        let e = Grid::new(vec![axis("dt", "1"), axis("dt", "2")], &[]).unwrap_err();
        assert!(e.contains("given twice"), "{e}");
    }

    #[test]
    fn run_options_parse_their_own_way_and_refuse_bad_values() {
        assert_eq!(axis("seed", "0..3,7").texts, ["0", "1", "2", "7"]);
        assert_eq!(
            axis("latency", "0,20,50ms").cell(1, 0.0005),
            Cell::Float(20.0)
        );
        assert_eq!(
            axis("latency", "0,40 steps").cell(1, 0.0005),
            Cell::Float(20.0)
        );
        assert_eq!(axis("latency", "0,20").column(), "latency_ms");
        for (name, list) in [
            ("loss", "0,1.5"),
            ("latency", "0,-5ms"),
            ("latency", "fast"),
            ("seed", "-1"),
            ("seed", "3..3"),
            ("agents-per-process", "0"),
            ("a..b", "1"),
            ("dt", "1,,2"),
        ] {
            assert!(Axis::parse(name, list).is_err(), "{name}={list}");
        }
        assert!(Axis::parse_vary("dt").is_err());
    }

    #[test]
    fn field_columns_are_typed_by_their_values() {
        assert_eq!(
            axis("formation.followers", "10,30").cell(0, 1.0),
            Cell::Int(10)
        );
        assert_eq!(
            axis("gains.unified.c1", "1,0.5").cell(0, 1.0),
            Cell::Float(1.0)
        );
        assert_eq!(
            axis("scheme", "paper,unified").cell(1, 1.0),
            Cell::Text("unified".into())
        );
        assert_eq!(
            axis("leader.pose", "pi/2,1").cell(1, 1.0),
            Cell::Text("1".into())
        );
    }
}
