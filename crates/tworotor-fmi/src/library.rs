//! An FMU on disk and in memory: the parts of its archive that a run loads (modelDescription.xml
//! read in place; this platform's binary and `resources/` unpacked into a temporary directory,
//! removed on drop), its binary loaded with libloading and bound through `bindings`.
//!
//! Only what is loaded is unpacked: an FMU that carries every platform's binary (ours carry
//! Linux, Windows and aarch64 ones, about 2 MB each) costs the bytes of one of them.

use super::bindings::Bindings;
use super::{FmiError, ModelDescription, Version, parse_model_description};
use std::io::{Read, Seek};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

/// A loaded FMU: its description, its unpacked directory (removed on drop) and its library.
pub struct Fmu {
    /// The parsed model description.
    pub md: ModelDescription,
    /// Where the .fmu came from.
    pub path: PathBuf,
    pub(super) api: Bindings,
    _lib: libloading::Library,
    pub(super) dir: PathBuf,
}

impl std::fmt::Debug for Fmu {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Fmu")
            .field("path", &self.path)
            .field("model", &self.md.model_name)
            .finish()
    }
}

impl Drop for Fmu {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

static UNIQUE: AtomicU64 = AtomicU64::new(0);

/// A fresh, empty directory under the system temp dir for one FMU's unpacked files.
fn fresh_dir(path: &Path) -> Result<PathBuf, FmiError> {
    let dir = std::env::temp_dir().join(format!(
        "tworotor-fmu-{}-{}",
        std::process::id(),
        UNIQUE.fetch_add(1, Ordering::Relaxed)
    ));
    std::fs::create_dir_all(dir.join("resources")).map_err(|e| FmiError::File {
        path: path.to_path_buf(),
        msg: format!("cannot create {}: {e}", dir.display()),
    })?;
    Ok(dir)
}

/// An FMU archive opened for reading, with `path` to name it in messages.
struct Archive<R> {
    zip: zip::ZipArchive<R>,
    path: PathBuf,
}

impl<R: Read + Seek> Archive<R> {
    fn open(path: &Path, r: R) -> Result<Self, FmiError> {
        let zip = zip::ZipArchive::new(r).map_err(|e| FmiError::File {
            path: path.to_path_buf(),
            msg: format!("not a valid zip archive: {e}"),
        })?;
        Ok(Archive {
            zip,
            path: path.to_path_buf(),
        })
    }

    fn err(&self, msg: String) -> FmiError {
        FmiError::File {
            path: self.path.clone(),
            msg,
        }
    }

    /// The text of entry `name`, or None if the archive has no such entry.
    fn text(&mut self, name: &str) -> Result<Option<String>, FmiError> {
        let path = self.path.clone();
        let err = |e: &dyn std::fmt::Display| FmiError::File {
            path: path.clone(),
            msg: format!("cannot read {name}: {e}"),
        };
        let mut s = String::new();
        match self.zip.by_name(name) {
            Ok(mut f) => f
                .read_to_string(&mut s)
                .map_err(|e| err(&e))
                .map(|_| Some(s)),
            Err(zip::result::ZipError::FileNotFound) => Ok(None),
            Err(e) => Err(err(&e)),
        }
    }

    /// The names of the folders under `binaries/`, for the message of a missing platform.
    fn platforms(&self) -> Vec<String> {
        let mut have: Vec<String> = self
            .zip
            .file_names()
            .filter_map(|n| n.strip_prefix("binaries/")?.split('/').next())
            .filter(|p| !p.is_empty())
            .map(str::to_string)
            .collect();
        have.sort();
        have.dedup();
        have
    }

    /// Unpacks every entry for which `want(name)` holds into `dir`, keeping its relative path;
    /// an entry whose path would leave `dir` is an error.
    fn unpack(&mut self, dir: &Path, want: impl Fn(&str) -> bool) -> Result<usize, FmiError> {
        let mut n = 0;
        for i in 0..self.zip.len() {
            let mut f = self.zip.by_index(i).map_err(|e| FmiError::File {
                path: self.path.clone(),
                msg: format!("cannot extract entry {i}: {e}"),
            })?;
            if !want(f.name()) {
                continue;
            }
            let rel = f.enclosed_name().ok_or_else(|| FmiError::File {
                path: self.path.clone(),
                msg: format!("cannot extract {}: the path leaves the archive", f.name()),
            })?;
            let to = dir.join(rel);
            let io = |e: std::io::Error| FmiError::File {
                path: self.path.clone(),
                msg: format!("cannot extract {}: {e}", to.display()),
            };
            if f.is_dir() {
                std::fs::create_dir_all(&to).map_err(io)?;
                continue;
            }
            if let Some(p) = to.parent() {
                std::fs::create_dir_all(p).map_err(io)?;
            }
            let mut out = std::fs::File::create(&to).map_err(io)?;
            std::io::copy(&mut f, &mut out).map_err(io)?;
            n += 1;
        }
        Ok(n)
    }
}

/// The binaries folder of a Linux FMU for the CPU `arch` (`std::env::consts::ARCH`): FMI 3's
/// `<arch>-linux`; FMI 2 names only x86 (`linux32`, `linux64`), so other CPUs have none.
fn platform_for(arch: &str, v: Version) -> Result<String, String> {
    match (v, arch) {
        (Version::V3, "x86_64" | "aarch64" | "x86") => Ok(format!("{arch}-linux")),
        (Version::V2, "x86_64") => Ok("linux64".into()),
        (Version::V2, "x86") => Ok("linux32".into()),
        (Version::V2, _) => Err(format!(
            "FMI 2.0 has no standard binaries folder for {arch} Linux (only linux32 and linux64): use an FMI 3.0 FMU ({arch}-linux)"
        )),
        (Version::V3, _) => Err(format!(
            "FMI 3.0 defines no binaries folder for {arch} Linux (x86-linux, x86_64-linux, aarch64-linux)"
        )),
    }
}

impl Fmu {
    /// Loads an FMU file (FMI 2.0 or 3.0 co-simulation).
    pub fn load(path: &Path) -> Result<Arc<Fmu>, FmiError> {
        let f = std::fs::File::open(path).map_err(|e| FmiError::File {
            path: path.to_path_buf(),
            msg: e.to_string(),
        })?;
        Self::load_archive(path, std::io::BufReader::new(f))
    }

    /// Loads an FMU from its archive `r` (a file, or an SSP's entry held in memory); `path`
    /// names it in messages. Reads modelDescription.xml in place and unpacks only this
    /// platform's binary and `resources/`.
    pub fn load_archive(path: &Path, r: impl Read + Seek) -> Result<Arc<Fmu>, FmiError> {
        let mut z = Archive::open(path, r)?;
        let xml = z
            .text("modelDescription.xml")?
            .ok_or_else(|| z.err("no readable modelDescription.xml in the archive".into()))?;
        let md = parse_model_description(&xml, path)?;
        let plat = platform_for(std::env::consts::ARCH, md.version).map_err(|msg| z.err(msg))?;
        let libname = format!("binaries/{plat}/{}.so", md.model_identifier);
        if z.zip.index_for_name(&libname).is_none() {
            return Err(FmiError::Platform {
                path: path.to_path_buf(),
                want: libname,
                have: z.platforms().join(", "),
            });
        }
        let dir = fresh_dir(path)?;
        let unpacked = z.unpack(&dir, |n| n == libname || n.starts_with("resources/"));
        let r = unpacked.and_then(|_| Self::open_library(path, &dir, &libname, md));
        if r.is_err() {
            let _ = std::fs::remove_dir_all(&dir);
        }
        r
    }

    /// Loads the unpacked binary `libname` under `dir` and binds the standard's functions.
    fn open_library(
        path: &Path,
        dir: &Path,
        libname: &str,
        md: ModelDescription,
    ) -> Result<Arc<Fmu>, FmiError> {
        let lib_path = dir.join(libname);
        // SAFETY: loading a shared library runs its initializers; an FMU's binary is code the
        // user chose to run, as with any FMI tool.
        let lib = unsafe { libloading::Library::new(&lib_path) }.map_err(|e| FmiError::File {
            path: path.to_path_buf(),
            msg: format!("cannot load {}: {e}", lib_path.display()),
        })?;
        let api = Bindings::bind(&lib, md.version, path, libname)?;
        Ok(Arc::new(Fmu {
            md,
            path: path.to_path_buf(),
            api,
            _lib: lib,
            dir: dir.to_path_buf(),
        }))
    }

    /// The unpacked directory: this platform's binary under `binaries/` and `resources/`.
    pub fn dir(&self) -> &Path {
        &self.dir
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_binaries_folder_follows_the_cpu() {
        let p = |arch, v| platform_for(arch, v);
        assert_eq!(p("x86_64", Version::V2).as_deref(), Ok("linux64"));
        assert_eq!(p("x86_64", Version::V3).as_deref(), Ok("x86_64-linux"));
        assert_eq!(p("aarch64", Version::V3).as_deref(), Ok("aarch64-linux"));
        let e = p("aarch64", Version::V2).expect_err("FMI 2 names no aarch64 folder");
        assert!(e.contains("no standard binaries folder for aarch64"), "{e}");
        assert!(p("riscv64", Version::V3).is_err());
    }
}
