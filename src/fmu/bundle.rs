//! What an FMU carries of its model: every file the model read (the model, its imports,
//! its maps and its input tables) under the paths the model names them by, and the
//! values and choices given beside it at export (`--set`, `--params`, `--quasi-static`),
//! in `resources/shhs/`. The runtime library checks and derives the model from these
//! exactly as the export did, so the two agree on every variable.

use crate::error::Error;
use crate::model::{self, LoadOptions};
use serde_json::{json, Value};
use shhs_compiler::codegen::Series;
use shhs_compiler::equations::StateSpace;
use shhs_compiler::units::Dim;
use shhs_compiler::{Loader, Overrides};
use std::cell::RefCell;
use std::collections::BTreeMap;
use std::path::Path;

/// Where the manifest sits inside `resources/`.
pub const MANIFEST: &str = "shhs/manifest.json";
/// The manifest's format; the runtime refuses any other. 2: each file with its SHA-256.
const FORMAT: u64 = 2;

#[derive(Clone, Debug, Default, PartialEq)]
pub struct Bundle {
    /// The model's file, as the model's paths are written relative to it.
    pub root: String,
    /// Parameter values given at export (SI, and the dimension of the unit they were
    /// written with), and where each was given.
    pub values: BTreeMap<String, (f64, Option<Dim>)>,
    pub origins: BTreeMap<String, String>,
    /// The storages held in equilibrium.
    pub quasi_static: Vec<String>,
    /// (the path the model reads it by, its text), in the order first read.
    pub files: Vec<(String, String)>,
    /// A nominal magnitude per state (`StateSpace::states` order): the importer's
    /// absolute tolerances are scaled by them.
    pub nominals: Vec<f64>,
}

/// Reads from disk as `FsLoader` does and keeps every text it read.
struct Recording {
    files: RefCell<Vec<(String, String)>>,
}

impl Recording {
    fn keep(&self, path: &str, text: &str) {
        let mut files = self.files.borrow_mut();
        if !files.iter().any(|(p, _)| p == path) {
            files.push((path.to_string(), text.to_string()));
        }
    }
}

impl Loader for Recording {
    fn load(&self, path: &str) -> Result<String, String> {
        let text = crate::FsLoader.load(path)?;
        self.keep(path, &text);
        Ok(text)
    }
    fn table_columns(&self, path: &str) -> Result<Vec<String>, String> {
        let text = self.load(path)?;
        shhs_runtime::table::header(&text).map_err(|e| e.to_string())
    }
}

/// Serves a bundle's files, and nothing else.
struct Files<'a>(&'a [(String, String)]);

impl Loader for Files<'_> {
    fn load(&self, path: &str) -> Result<String, String> {
        (self.0.iter().find(|(p, _)| p == path))
            .map(|(_, t)| t.clone())
            .ok_or_else(|| "not in the FMU's resources".to_string())
    }
    fn table_columns(&self, path: &str) -> Result<Vec<String>, String> {
        let text = self.load(path)?;
        shhs_runtime::table::header(&text).map_err(|e| e.to_string())
    }
}

impl Bundle {
    /// Load the model at `file` as every command does, keeping what it read.
    pub fn gather(file: &str, o: &LoadOptions) -> Result<Bundle, Error> {
        if o.backward {
            return Err(Error::Usage(
                "an FMU carries the model as written, forward: leave out --backward".into(),
            ));
        }
        let recording = Recording {
            files: RefCell::new(Vec::new()),
        };
        model::load_with(file, o, &recording)?;
        let overrides = model::overrides(o).map_err(Error::Usage)?;
        Ok(Bundle {
            root: file.to_string(),
            values: overrides.values,
            origins: overrides.origins,
            quasi_static: overrides.quasi_static,
            files: recording.files.into_inner(),
            nominals: Vec::new(),
        })
    }

    /// The compiler's overrides: the export's values, then `set` (SI, by name), each
    /// named as the importer's in messages.
    pub fn overrides(&self, set: &[(String, f64)]) -> Overrides {
        let mut o = Overrides {
            values: self.values.clone(),
            origins: self.origins.clone(),
            quasi_static: self.quasi_static.clone(),
            ..Overrides::default()
        };
        for (name, v) in set {
            o.values.insert(name.clone(), (*v, None));
            o.origins
                .insert(name.clone(), format!("the importer's value of `{name}`"));
        }
        o
    }

    /// Check and derive the model from the bundle's files, with `set` replacing values:
    /// the diagnostics of a value the model refuses (a `require`, a negative mass) are
    /// the error.
    pub fn derive(&self, set: &[(String, f64)]) -> Result<StateSpace, Error> {
        let r = shhs_compiler::check(&self.root, &Files(&self.files), &self.overrides(set))
            .map_err(|failure| Error::Diagnostics {
                file: self.root.clone(),
                failure,
                usage: false,
            })?;
        model::derive(&r, false)
    }

    /// The input tables of `ss`, from the bundle's copies.
    pub fn series(&self, ss: &StateSpace) -> Result<Vec<Series>, Error> {
        let files = Files(&self.files);
        crate::simulate::load_series_from(ss, None, &|p| files.load(p))
    }

    /// Where file `k` is kept inside `resources/`: numbered (two files may share a name)
    /// and named as the model names it, so a reader of the FMU can tell them apart.
    pub fn resource(&self, k: usize) -> String {
        let base = Path::new(&self.files[k].0)
            .file_name()
            .map_or_else(|| "file".into(), |n| n.to_string_lossy().into_owned());
        format!("shhs/files/{k}-{base}")
    }

    pub fn manifest(&self) -> String {
        let dim = |d: &Option<Dim>| d.map_or(Value::Null, |d| json!(d.0));
        let values: serde_json::Map<String, Value> = (self.values.iter())
            .map(|(k, (v, d))| (k.clone(), json!([v, dim(d)])))
            .collect();
        let files: Vec<Value> = (0..self.files.len())
            .map(|k| {
                json!({
                    "path": self.files[k].0,
                    "resource": self.resource(k),
                    "sha256": crate::digest::text(&self.files[k].1),
                })
            })
            .collect();
        let m = json!({
            "format": FORMAT,
            "generator": format!("shhs {}", env!("CARGO_PKG_VERSION")),
            "root": self.root,
            "values": values,
            "origins": self.origins,
            "quasi_static": self.quasi_static,
            "files": files,
            "nominals": self.nominals,
        });
        serde_json::to_string_pretty(&m).expect("a JSON value prints")
    }

    /// Read a bundle back from an unpacked FMU's `resources/` folder; its manifest's
    /// text too (the FMU's GUID is a digest of it).
    pub fn read(resources: &Path) -> Result<(Bundle, String), String> {
        let path = resources.join(MANIFEST);
        let text = std::fs::read_to_string(&path)
            .map_err(|e| format!("cannot read `{}`: {e}", path.display()))?;
        let m: Value = serde_json::from_str(&text)
            .map_err(|e| format!("`{}` is not the manifest shhs writes: {e}", path.display()))?;
        if m["format"].as_u64() != Some(FORMAT) {
            return Err(format!(
                "`{}` is of another format than this runtime reads ({FORMAT})",
                path.display()
            ));
        }
        let bad = |what: &str| format!("`{}`: {what} is missing or malformed", path.display());
        let string =
            |v: &Value, what: &str| v.as_str().map(str::to_string).ok_or_else(|| bad(what));
        let mut b = Bundle {
            root: string(&m["root"], "root")?,
            ..Bundle::default()
        };
        for (k, v) in m["values"].as_object().ok_or_else(|| bad("values"))? {
            let number = v[0].as_f64().ok_or_else(|| bad("a value"))?;
            let dim = match &v[1] {
                Value::Null => None,
                d => {
                    let e: Vec<i8> = (d.as_array().ok_or_else(|| bad("a unit"))?.iter())
                        .map(|x| x.as_i64().and_then(|x| i8::try_from(x).ok()))
                        .collect::<Option<_>>()
                        .ok_or_else(|| bad("a unit"))?;
                    Some(Dim(e.try_into().map_err(|_| bad("a unit"))?))
                }
            };
            b.values.insert(k.clone(), (number, dim));
        }
        for (k, v) in m["origins"].as_object().ok_or_else(|| bad("origins"))? {
            b.origins.insert(k.clone(), string(v, "an origin")?);
        }
        for v in m["quasi_static"]
            .as_array()
            .ok_or_else(|| bad("quasi_static"))?
        {
            b.quasi_static.push(string(v, "a storage")?);
        }
        for v in m["nominals"].as_array().ok_or_else(|| bad("nominals"))? {
            b.nominals.push(v.as_f64().ok_or_else(|| bad("a nominal"))?);
        }
        for f in m["files"].as_array().ok_or_else(|| bad("files"))? {
            let resource = string(&f["resource"], "a file's resource")?;
            // Only a path inside `resources/`: a manifest is data, not a licence to read.
            if resource.split('/').any(|c| c == ".." || c.is_empty()) {
                return Err(bad("a file's resource"));
            }
            let p = resources.join(&resource);
            let text = std::fs::read_to_string(&p)
                .map_err(|e| format!("cannot read `{}`: {e}", p.display()))?;
            // The manifest names each file by its contents, and the GUID digests the
            // manifest: an edited file is not the model that was exported.
            if Some(crate::digest::text(&text).as_str()) != f["sha256"].as_str() {
                return Err(format!(
                    "`{}` is not the file that was exported (its contents changed since): export the FMU again from the model",
                    p.display()
                ));
            }
            b.files.push((string(&f["path"], "a file's path")?, text));
        }
        Ok((b, text))
    }
}
