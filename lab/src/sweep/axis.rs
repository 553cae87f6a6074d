//! The grid's axes: `PATH=V1,V2,…` parsed, and their product.

use anyhow::{bail, ensure};

/// One `--set`: a dotted path and the values it takes.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    /// The dotted path into the experiment file.
    pub path: String,
    /// Its values, in order.
    pub values: Vec<toml::Value>,
}

impl Axis {
    /// Parses `PATH=V1,V2,…`. Each value is read as TOML (a number, a boolean, a quoted string,
    /// an array, an inline table); a bare word that is no TOML is a string. Commas inside
    /// brackets, braces or quotes belong to the value.
    ///
    /// # Errors
    /// No `=`, an empty path or field name, no value, unbalanced brackets or quotes.
    pub fn parse(text: &str) -> anyhow::Result<Axis> {
        let Some((path, values)) = text.split_once('=') else {
            bail!("--set {text:?}: write PATH=V1,V2,… (e.g. network.links.loss=0,0.2)");
        };
        let path = path.trim();
        ensure!(
            !path.is_empty() && path.split('.').all(|p| !p.is_empty()),
            "--set {text:?}: {path:?} is no dotted path"
        );
        let values: Vec<toml::Value> =
            split_top_level(values, text)?.into_iter().map(|v| value(&v)).collect();
        ensure!(!values.is_empty(), "--set {text:?}: no values");
        Ok(Axis { path: path.to_owned(), values })
    }
}

/// A value as TOML, or as a string when it is none.
fn value(text: &str) -> toml::Value {
    let text = text.trim();
    match format!("v = {text}").parse::<toml::Table>() {
        Ok(mut t) => t.remove("v").unwrap_or_else(|| toml::Value::String(text.to_owned())),
        Err(_) => toml::Value::String(text.to_owned()),
    }
}

/// Splits on the commas that are outside brackets, braces and quotes.
fn split_top_level(text: &str, whole: &str) -> anyhow::Result<Vec<String>> {
    let (mut out, mut cur, mut depth, mut quote) = (Vec::new(), String::new(), 0i32, None);
    for c in text.chars() {
        match (quote, c) {
            (Some(q), c) if c == q => quote = None,
            (Some(_), _) => {}
            (None, '"' | '\'') => quote = Some(c),
            (None, '[' | '{') => depth += 1,
            (None, ']' | '}') => depth -= 1,
            (None, ',') if depth == 0 => {
                out.push(std::mem::take(&mut cur));
                continue;
            }
            _ => {}
        }
        ensure!(depth >= 0, "--set {whole:?}: a closing bracket without its opening one");
        cur.push(c);
    }
    ensure!(depth == 0 && quote.is_none(), "--set {whole:?}: unbalanced brackets or quotes");
    out.push(cur);
    ensure!(out.iter().all(|v| !v.trim().is_empty()), "--set {whole:?}: an empty value");
    Ok(out)
}

/// Every point of the grid, the first axis varying slowest.
pub fn grid(axes: &[Axis]) -> Vec<Vec<toml::Value>> {
    let mut points = vec![Vec::new()];
    for axis in axes {
        points = points
            .into_iter()
            .flat_map(|p| {
                axis.values.iter().map(move |v| {
                    let mut q = p.clone();
                    q.push(v.clone());
                    q
                })
            })
            .collect();
    }
    points
}
