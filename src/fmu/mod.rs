//! FMU export (FMI 2.0, model exchange and co-simulation): the model's files bundled into
//! `resources/` (`bundle`), its variables and `modelDescription.xml` (`description`), the
//! zip (`export`). The FMI functions themselves are the `shhs-fmu` crate (`fmu/`), a
//! shared library that loads the bundle when an importer instantiates the FMU.

pub mod bundle;
pub mod description;
pub mod export;

use std::path::PathBuf;

/// The folder an importer's `fmuResourceLocation` names: a `file:` URI (`file:///a/b`,
/// `file://localhost/a/b`, `file:/a/b`), its `%XX` escapes decoded.
pub fn resource_folder(uri: &str) -> Result<PathBuf, String> {
    let rest = (uri
        .strip_prefix("file://localhost/")
        .map(|r| format!("/{r}")))
    .or_else(|| uri.strip_prefix("file:///").map(|r| format!("/{r}")))
    .or_else(|| uri.strip_prefix("file:/").map(|r| format!("/{r}")))
    .ok_or_else(|| {
        format!("the resource location `{uri}` is not a `file:` URI of a local folder")
    })?;
    let b = rest.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' {
            let hex = b
                .get(i + 1..i + 3)
                .and_then(|h| std::str::from_utf8(h).ok());
            let byte = hex.and_then(|h| u8::from_str_radix(h, 16).ok());
            let byte = byte.ok_or_else(|| {
                format!("the resource location `{uri}` has a `%` that escapes nothing")
            })?;
            out.push(byte);
            i += 3;
        } else {
            out.push(b[i]);
            i += 1;
        }
    }
    use std::os::unix::ffi::OsStringExt;
    Ok(PathBuf::from(std::ffi::OsString::from_vec(out)))
}

#[cfg(test)]
mod tests {
    use super::resource_folder;
    use std::path::Path;

    #[test]
    fn file_uris_name_local_folders() {
        for uri in [
            "file:///tmp/a%20b/resources",
            "file://localhost/tmp/a%20b/resources",
            "file:/tmp/a%20b/resources",
        ] {
            assert_eq!(
                resource_folder(uri).unwrap(),
                Path::new("/tmp/a b/resources"),
                "{uri}"
            );
        }
        assert!(resource_folder("http://example.com/r").is_err());
        assert!(resource_folder("file:///tmp/%zz").is_err());
    }
}
