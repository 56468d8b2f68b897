//! Writing a result file as a user expects of the path they gave: a regular file is
//! replaced whole or not at all (a temporary beside it, renamed over it, its permissions
//! kept); a link is followed and its target written; a device, a FIFO or a socket is
//! written to as it is (`-o /dev/stdout`), never replaced by a regular file; a read-only
//! file is refused. Every error names the path the user gave.

use std::fs;
use std::io::Write;
use std::os::unix::fs::FileTypeExt;
use std::path::{Path, PathBuf};

/// Write `text` to `path`.
pub fn write(path: &str, text: &str) -> Result<(), String> {
    write_bytes(path, text.as_bytes())
}

/// Write `bytes` to `path` (an FMU, a zip): as `write`.
pub fn write_bytes(path: &str, text: &[u8]) -> Result<(), String> {
    let fail = |why: String| format!("cannot write `{path}`: {why}");
    let target = follow(Path::new(path)).map_err(fail)?;
    match fs::metadata(&target) {
        Ok(m) if m.is_dir() => Err(fail("it is a folder".into())),
        Ok(m) if is_special(&m.file_type()) => {
            let mut f = fs::OpenOptions::new()
                .write(true)
                .open(&target)
                .map_err(|e| fail(reason(&e)))?;
            f.write_all(text)
                .and_then(|()| f.flush())
                .map_err(|e| fail(reason(&e)))
        }
        Ok(m) if m.permissions().readonly() => Err(fail(
            "it is read-only: write elsewhere, or make it writable".into(),
        )),
        Ok(m) => replace(&target, text, Some(m.permissions())).map_err(fail),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            replace(&target, text, None).map_err(fail)
        }
        Err(e) => Err(fail(reason(&e))),
    }
}

/// Whether `path` is (or would be) a regular file, not a device, FIFO or socket: where a
/// result's sidecar (`OUT.json`) goes beside it.
pub fn is_regular(path: &str) -> bool {
    follow(Path::new(path))
        .ok()
        .is_none_or(|t| fs::metadata(t).map_or(true, |m| !is_special(&m.file_type())))
}

fn is_special(t: &fs::FileType) -> bool {
    t.is_char_device() || t.is_block_device() || t.is_fifo() || t.is_socket()
}

/// The file a path names once its links are followed (up to 40, as the kernel does);
/// a dangling link names the file it would create.
fn follow(path: &Path) -> Result<PathBuf, String> {
    let mut p = path.to_path_buf();
    for _ in 0..40 {
        match fs::symlink_metadata(&p) {
            Ok(m) if m.file_type().is_symlink() => {
                let to = fs::read_link(&p).map_err(|e| reason(&e))?;
                p = match p.parent() {
                    Some(dir) if to.is_relative() => dir.join(to),
                    _ => to,
                };
            }
            _ => return Ok(p),
        }
    }
    Err("too many levels of links".into())
}

/// A temporary in the same folder, written and synced, then renamed over `target`.
fn replace(target: &Path, text: &[u8], perms: Option<fs::Permissions>) -> Result<(), String> {
    let dir = match target.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = target
        .file_name()
        .ok_or_else(|| "it names no file".to_string())?
        .to_string_lossy();
    let tmp = dir.join(format!(".{name}.shhs-{}.tmp", std::process::id()));
    let written = (|| {
        let mut f = fs::File::create(&tmp)?;
        f.write_all(text)?;
        if let Some(p) = perms {
            f.set_permissions(p)?;
        }
        f.sync_all()?;
        fs::rename(&tmp, target)
    })();
    written.map_err(|e| {
        let _ = fs::remove_file(&tmp);
        reason(&e)
    })
}

fn reason(e: &std::io::Error) -> String {
    match e.kind() {
        std::io::ErrorKind::NotFound => "its folder does not exist".into(),
        std::io::ErrorKind::PermissionDenied => "permission denied".into(),
        _ => e.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("shhs-output-{name}-{}", std::process::id()));
        let _ = fs::remove_dir_all(&d);
        fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_regular_file_is_replaced_with_its_permissions() {
        use std::os::unix::fs::PermissionsExt;
        let d = dir("regular");
        let f = d.join("out.csv");
        fs::write(&f, "old").unwrap();
        fs::set_permissions(&f, fs::Permissions::from_mode(0o640)).unwrap();
        write(f.to_str().unwrap(), "new").unwrap();
        assert_eq!(fs::read_to_string(&f).unwrap(), "new");
        assert_eq!(
            fs::metadata(&f).unwrap().permissions().mode() & 0o777,
            0o640
        );
        assert_eq!(fs::read_dir(&d).unwrap().count(), 1, "no temporary left");
    }

    #[test]
    fn a_link_is_followed_and_stays_a_link() {
        let d = dir("link");
        let real = d.join("real.csv");
        fs::write(&real, "old").unwrap();
        let link = d.join("link.csv");
        std::os::unix::fs::symlink("real.csv", &link).unwrap();
        write(link.to_str().unwrap(), "new").unwrap();
        assert!(fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink());
        assert_eq!(fs::read_to_string(&real).unwrap(), "new");
    }

    #[test]
    fn devices_are_written_to_not_replaced() {
        write("/dev/null", "anything").unwrap();
        assert!(fs::metadata("/dev/null")
            .unwrap()
            .file_type()
            .is_char_device());
        let e = write("/dev/full", "anything").unwrap_err();
        assert!(e.contains("`/dev/full`"), "{e}");
        assert!(fs::metadata("/dev/full")
            .unwrap()
            .file_type()
            .is_char_device());
    }

    #[test]
    fn errors_name_the_path_given() {
        let d = dir("errors");
        let ro = d.join("ro.csv");
        fs::write(&ro, "keep").unwrap();
        let mut p = fs::metadata(&ro).unwrap().permissions();
        p.set_readonly(true);
        fs::set_permissions(&ro, p).unwrap();
        let e = write(ro.to_str().unwrap(), "new").unwrap_err();
        assert!(e.contains("read-only") && e.contains("ro.csv"), "{e}");
        assert_eq!(fs::read_to_string(&ro).unwrap(), "keep");
        let e = write(d.join("no/such/dir.csv").to_str().unwrap(), "x").unwrap_err();
        assert!(e.contains("no/such/dir.csv") && e.contains("folder"), "{e}");
        let e = write(d.to_str().unwrap(), "x").unwrap_err();
        assert!(e.contains("folder"), "{e}");
    }
}
