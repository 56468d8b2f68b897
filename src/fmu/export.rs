//! `shhs fmu`: the model as an FMI 2.0 or 3.0 unit. The zip holds `modelDescription.xml`,
//! the runtime library (`libshhs_fmu.so`, built with the workspace, which serves both
//! versions, copied to `binaries/linux64/<modelIdentifier>.so` for FMI 2.0 and to
//! `binaries/x86_64-linux/` for 3.0) and the bundle in `resources/shhs/`, which
//! the library checks, derives and JIT-compiles when an importer instantiates it.

use super::bundle::{Bundle, MANIFEST};
use super::description::{self, Experiment, Kind, Layout, Version};
use crate::error::Error;
use crate::model::LoadOptions;
use shhs_compiler::codegen::{CompileOptions, CompiledModel, Simulation};
use shhs_runtime::{integrate, Method, Options};
use std::io::Write as _;
use std::path::PathBuf;

/// The file name of the runtime library cargo builds.
pub const RUNTIME: &str = "libshhs_fmu.so";
/// Where to find it when it is not beside the `shhs` executable.
pub const RUNTIME_ENV: &str = "SHHS_FMU_RUNTIME";

pub struct Request {
    pub out: String,
    pub version: Version,
    pub kind: Kind,
    pub load: LoadOptions,
}

/// What was written.
pub struct Exported {
    pub identifier: String,
    pub layout: Layout,
    pub events: usize,
    pub files: usize,
    pub bytes: usize,
    pub stop: f64,
    /// Said on stderr: what the export could not do as well as it would like.
    pub warnings: Vec<String>,
}

/// The runtime library: `$SHHS_FMU_RUNTIME`, else beside the running executable.
pub fn runtime_library() -> Result<PathBuf, Error> {
    let path = match std::env::var_os(RUNTIME_ENV) {
        Some(p) => PathBuf::from(p),
        None => std::env::current_exe()
            .map_err(|e| Error::Usage(format!("cannot tell where shhs runs from: {e}")))?
            .with_file_name(RUNTIME),
    };
    if path.is_file() {
        Ok(path)
    } else {
        Err(Error::Usage(format!(
            "the FMU runtime library `{}` is missing: build it with `cargo build --release -p shhs-fmu` (it lands beside `shhs`), or name it with {RUNTIME_ENV}",
            path.display()
        )))
    }
}

/// The FMU's `modelDescription.xml`, its bundle (with the nominals filled in) and what
/// the export says about them: everything but the packing.
pub fn describe(
    file: &str,
    version: Version,
    kind: Kind,
    load: &LoadOptions,
) -> Result<(String, Bundle, Exported), Error> {
    let mut bundle = Bundle::gather(file, load)?;
    // From the bundle, as the runtime will: proof that it carries all the model reads.
    let ss = bundle.derive(&[])?;
    description::check_names(&ss, version)?;
    let model = CompiledModel::new(&ss, &CompileOptions::default())
        .map_err(|e| Error::Model(e.to_string()))?;
    let events = model.fns.conditions.map_or(0, |f| f.outputs);
    let series = bundle.series(&ss)?;
    let stop = crate::simulate::default_t_end(&series)?;
    let mut breaks: Vec<f64> = series
        .iter()
        .flat_map(|s| s.times.iter().copied())
        .collect();
    breaks.sort_by(f64::total_cmp);
    let step = (breaks.windows(2).map(|w| w[1] - w[0]))
        .filter(|d| *d > 0.0)
        .fold(f64::INFINITY, f64::min);
    let step = if step.is_finite() { step } else { stop / 500.0 };
    let mut warnings = Vec::new();
    // The nominal of a state is the largest magnitude it takes over the default
    // experiment: an importer's absolute tolerance is its relative one times the
    // nominal, and a hose's oil volume of 1e-5 m³ under a nominal of 1 would be held
    // to 1e-5 of itself where its pressure needs 1e-9.
    let mut sim = Simulation::new(&model, series).map_err(Error::Model)?;
    let mut x = sim.initial();
    let mut largest: Vec<f64> = x.iter().map(|v| v.abs()).collect();
    let options = Options {
        method: Method::Rodas4,
        ..Options::default()
    };
    let ran = integrate(&mut sim, 0.0, stop, &mut x, &options, &mut |_, x| {
        for (m, v) in largest.iter_mut().zip(x) {
            *m = m.max(v.abs());
        }
    });
    if let Err(f) = ran {
        warnings.push(format!(
            "the default experiment did not run to its end ({}): the states' nominals are their magnitudes up to t = {} s",
            crate::simulate::describe_failure(&ss, &f),
            f.t
        ));
    }
    bundle.nominals = (largest.iter())
        .map(|&m| if m > 0.0 && m.is_finite() { m } else { 1.0 })
        .collect();
    let manifest = bundle.manifest();
    let guid = description::guid(&manifest, &ss);
    let experiment = Experiment {
        stop,
        tolerance: 1e-6,
        step,
    };
    let xml = description::xml(
        &ss,
        version,
        kind,
        &guid,
        &bundle.nominals,
        events,
        &experiment,
    );
    let exported = Exported {
        identifier: description::identifier(&ss.name),
        layout: Layout::of(&ss, events),
        events,
        files: bundle.files.len(),
        bytes: 0,
        stop,
        warnings,
    };
    Ok((xml, bundle, exported))
}

/// Write the FMU.
pub fn export(file: &str, req: &Request) -> Result<Exported, Error> {
    let library = runtime_library()?;
    let resolved = crate::model::load(file, &req.load)?;
    let ss = crate::model::derive(&resolved, false)?;
    crate::files::refuse_sources(
        &resolved,
        &ss,
        &[req.load.params.as_deref()],
        &[Some(&req.out)],
    )?;
    let (xml, bundle, mut exported) = describe(file, req.version, req.kind, &req.load)?;
    let so = std::fs::read(&library)
        .map_err(|e| Error::Usage(format!("cannot read `{}`: {e}", library.display())))?;
    let mut zip = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let deflate = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated);
    let mut add = |name: &str, bytes: &[u8]| -> Result<(), Error> {
        let fail = |e: &dyn std::fmt::Display| Error::Usage(format!("cannot pack `{name}`: {e}"));
        zip.start_file(name, deflate).map_err(|e| fail(&e))?;
        zip.write_all(bytes).map_err(|e| fail(&e))
    };
    add("modelDescription.xml", xml.as_bytes())?;
    add(
        &format!("{}/{}.so", req.version.binaries(), exported.identifier),
        &so,
    )?;
    add(
        &format!("resources/{MANIFEST}"),
        bundle.manifest().as_bytes(),
    )?;
    for k in 0..bundle.files.len() {
        add(
            &format!("resources/{}", bundle.resource(k)),
            bundle.files[k].1.as_bytes(),
        )?;
    }
    let bytes = zip
        .finish()
        .map_err(|e| Error::Usage(format!("cannot pack the FMU: {e}")))?
        .into_inner();
    exported.bytes = bytes.len();
    crate::output::write_bytes(&req.out, &bytes).map_err(Error::Usage)?;
    Ok(exported)
}
