//! Line numbers for dotted field paths, from the spans the TOML parser keeps.

use std::collections::HashMap;

use toml::de::{DeTable, DeValue};

/// Where each key of a document starts, by dotted path (`object.shape.width`,
/// `variants[1].object.mass`, `object.shape.vertices[2]`).
pub(crate) struct LineIndex {
    lines: HashMap<String, (usize, usize)>,
}

impl LineIndex {
    pub(crate) fn new(text: &str) -> Self {
        let mut lines = HashMap::new();
        if let Ok(root) = DeTable::parse(text) {
            walk_table(text, "", root.get_ref(), &mut lines);
        }
        Self { lines }
    }

    /// The line and column of exactly `path`.
    pub(crate) fn exact(&self, path: &str) -> Option<(usize, usize)> {
        self.lines.get(path).copied()
    }

    /// The line and column of `path`, or of its nearest enclosing key that has one.
    pub(crate) fn locate(&self, path: &str) -> Option<(usize, usize)> {
        let mut p = path.to_string();
        loop {
            if let Some(hit) = self.lines.get(&p) {
                return Some(*hit);
            }
            let cut = p.rfind(['.', '['])?;
            p.truncate(cut);
        }
    }
}

/// 1-based line and column of a byte offset.
pub(crate) fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let mut end = offset.min(text.len());
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    let before = &text[..end];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

fn walk_table(text: &str, prefix: &str, table: &DeTable<'_>, out: &mut HashMap<String, (usize, usize)>) {
    for (key, value) in table.iter() {
        let path = if prefix.is_empty() { key.get_ref().to_string() } else { format!("{prefix}.{}", key.get_ref()) };
        out.entry(path.clone()).or_insert_with(|| line_column(text, key.span().start));
        walk_value(text, &path, value.get_ref(), out);
    }
}

fn walk_value(text: &str, path: &str, value: &DeValue<'_>, out: &mut HashMap<String, (usize, usize)>) {
    match value {
        DeValue::Table(t) => walk_table(text, path, t, out),
        DeValue::Array(items) => {
            for (i, item) in items.iter().enumerate() {
                let p = format!("{path}[{i}]");
                out.entry(p.clone()).or_insert_with(|| line_column(text, item.span().start));
                walk_value(text, &p, item.get_ref(), out);
            }
        }
        _ => {}
    }
}
