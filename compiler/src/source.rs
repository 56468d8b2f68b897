//! Source files, spans into them, and the loader through which the compiler reads files.
//!
//! The compiler does no I/O itself: the command-line program (or a test) hands it a
//! [`Loader`], so imports and table headers can come from disk or from memory alike.

use std::fmt;
use std::sync::Arc;

/// Index of a file in a [`SourceMap`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct FileId(pub u32);

/// A byte range in one source file. Synthesised nodes carry the span of what they came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Span {
    /// The file.
    pub file: FileId,
    /// Byte offset of the first byte.
    pub start: u32,
    /// Byte offset past the last byte.
    pub end: u32,
}

impl Span {
    /// The bytes `start..end` of `file`.
    pub fn new(file: FileId, start: usize, end: usize) -> Span {
        Span {
            file,
            start: start as u32,
            end: end as u32,
        }
    }
    /// Its length in bytes.
    pub fn len(&self) -> usize {
        (self.end - self.start) as usize
    }
    /// Whether it covers no byte.
    pub fn is_empty(&self) -> bool {
        self.end == self.start
    }
    /// From this span's start to `other`'s end.
    pub fn to(self, other: Span) -> Span {
        Span {
            file: self.file,
            start: self.start.min(other.start),
            end: self.end.max(other.end),
        }
    }
}

/// One loaded source file.
#[derive(Clone, Debug)]
pub struct SourceFile {
    /// The path as the user or the importing file wrote it, joined to the importer's folder.
    pub path: String,
    /// Its text.
    pub text: Arc<str>,
}

/// Every file read while compiling one model; `FileId`s index into it. Cloning shares
/// the texts.
#[derive(Clone, Debug, Default)]
pub struct SourceMap {
    files: Vec<SourceFile>,
}

impl SourceMap {
    /// Adds a file; its id.
    pub fn add(&mut self, path: String, text: impl Into<Arc<str>>) -> FileId {
        self.files.push(SourceFile {
            path,
            text: text.into(),
        });
        FileId(self.files.len() as u32 - 1)
    }
    /// The paths of every file loaded, the root first.
    pub fn paths(&self) -> impl Iterator<Item = &str> {
        self.files.iter().map(|f| f.path.as_str())
    }

    /// The file of `id`.
    pub fn get(&self, id: FileId) -> &SourceFile {
        &self.files[id.0 as usize]
    }
    /// The id of the file read from `path`.
    pub fn find(&self, path: &str) -> Option<FileId> {
        self.files
            .iter()
            .position(|f| f.path == path)
            .map(|i| FileId(i as u32))
    }
    /// 1-based line and column of a byte offset.
    pub fn line_col(&self, file: FileId, offset: u32) -> (usize, usize) {
        let text = &self.get(file).text;
        let offset = (offset as usize).min(text.len());
        let before = &text[..offset];
        let line = before.matches('\n').count() + 1;
        let col = before.rsplit('\n').next().map_or(0, |s| s.chars().count()) + 1;
        (line, col)
    }
    /// `path:line:col` of a span's start.
    pub fn locate(&self, span: Span) -> Location<'_> {
        let (line, col) = self.line_col(span.file, span.start);
        Location {
            path: &self.get(span.file).path,
            line,
            col,
        }
    }
}

/// A printable `path:line:col`.
pub struct Location<'a> {
    /// The file's path.
    pub path: &'a str,
    /// 1-based line.
    pub line: usize,
    /// 1-based column, in characters.
    pub col: usize,
}

impl fmt::Display for Location<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}:{}", self.path, self.line, self.col)
    }
}

/// A file written with lone carriage returns for line ends (classic Mac OS) read as
/// lines: each `\r` not followed by `\n` becomes `\n`, byte for byte, so that spans
/// are still the file's offsets and a `//` comment ends where its line does.
pub fn lone_cr_to_lf(text: String) -> String {
    if !text.contains('\r') {
        return text;
    }
    let b = text.as_bytes();
    let out: Vec<u8> = (0..b.len())
        .map(|i| {
            if b[i] == b'\r' && b.get(i + 1) != Some(&b'\n') {
                b'\n'
            } else {
                b[i]
            }
        })
        .collect();
    // Only ASCII bytes changed, for ASCII bytes: still UTF-8.
    String::from_utf8(out).unwrap_or(text)
}

/// Where the compiler gets the text of files it is asked to read.
pub trait Loader {
    /// The text of `path` (already joined to the importing file's folder).
    fn load(&self, path: &str) -> Result<String, String>;
    /// The column names of a CSV table, for checking `table(…)` inputs.
    fn table_columns(&self, path: &str) -> Result<Vec<String>, String>;
}

/// Join a path written in a file to that file's folder.
pub fn join_relative(importer: &str, written: &str) -> String {
    let p = std::path::Path::new(written);
    if p.is_absolute() {
        return written.to_string();
    }
    let base = std::path::Path::new(importer)
        .parent()
        .unwrap_or(std::path::Path::new(""));
    normalize(&base.join(p))
}

/// Lexical normalisation (`a/./b/../c` → `a/c`) so one file has one name.
fn normalize(p: &std::path::Path) -> String {
    use std::path::Component;
    let mut out: Vec<String> = Vec::new();
    let mut absolute = false;
    for c in p.components() {
        match c {
            Component::RootDir => absolute = true,
            Component::CurDir => {}
            Component::ParentDir => {
                if matches!(out.last(), Some(s) if s != "..") {
                    out.pop();
                } else {
                    out.push("..".into());
                }
            }
            Component::Normal(s) => out.push(s.to_string_lossy().into_owned()),
            Component::Prefix(pre) => out.push(pre.as_os_str().to_string_lossy().into_owned()),
        }
    }
    let joined = out.join("/");
    if absolute {
        format!("/{joined}")
    } else {
        joined
    }
}

/// A loader over in-memory files, for tests and for the fuzzer.
#[derive(Default)]
pub struct MemoryLoader {
    /// File texts by path.
    pub files: std::collections::BTreeMap<String, String>,
}

impl MemoryLoader {
    /// Adds a file.
    pub fn with(mut self, path: &str, text: &str) -> Self {
        self.files.insert(path.to_string(), text.to_string());
        self
    }
}

impl Loader for MemoryLoader {
    fn load(&self, path: &str) -> Result<String, String> {
        self.files
            .get(path)
            .cloned()
            .ok_or_else(|| "no such file".to_string())
    }
    fn table_columns(&self, path: &str) -> Result<Vec<String>, String> {
        // The same header reading as the command line's loader.
        shhs_runtime::table::header(&self.load(path)?).map_err(|e| e.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relative_paths_join_the_importers_folder() {
        assert_eq!(
            join_relative("models/shhs.shhs", "lib/h.shhs"),
            "models/lib/h.shhs"
        );
        assert_eq!(
            join_relative("models/ex/a.shhs", "../lib/h.shhs"),
            "models/lib/h.shhs"
        );
        assert_eq!(join_relative("a.shhs", "./b.shhs"), "b.shhs");
        assert_eq!(join_relative("/x/a.shhs", "b.shhs"), "/x/b.shhs");
    }
}
