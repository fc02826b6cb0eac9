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
    /// Taken (unloaded) first on drop.
    lib: Option<libloading::Library>,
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
        // The library is unloaded before its directory goes: Windows cannot delete a DLL that is
        // still loaded (the unpacked FMU would stay behind in the temp dir).
        drop(self.lib.take());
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

/// Where an FMU keeps its binary for this host.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Platform {
    /// The folder under `binaries/`.
    dir: String,
    /// The shared library's extension.
    ext: &'static str,
}

impl Platform {
    /// The binary's path inside the FMU.
    fn member(&self, model_identifier: &str) -> String {
        format!("binaries/{}/{model_identifier}.{}", self.dir, self.ext)
    }
}

/// The binaries folder and library extension for the OS and CPU `os`, `arch`
/// (`std::env::consts`): FMI 3's `<arch>-<os>` (`x86_64-windows`, `aarch64-linux`); FMI 2 names
/// only x86 (`win64`, `linux32`, `darwin64`), so other CPUs have none.
fn platform_for(os: &str, arch: &str, v: Version) -> Result<Platform, String> {
    let (fmi3_os, fmi2_os, name, ext) = match os {
        "linux" => ("linux", "linux", "Linux", "so"),
        "windows" => ("windows", "win", "Windows", "dll"),
        "macos" => ("darwin", "darwin", "macOS", "dylib"),
        _ => return Err(format!("FMI defines no binaries folder for {os}")),
    };
    let dir = match (v, arch) {
        (Version::V3, "x86_64" | "aarch64" | "x86") => format!("{arch}-{fmi3_os}"),
        (Version::V2, "x86_64") => format!("{fmi2_os}64"),
        (Version::V2, "x86") => format!("{fmi2_os}32"),
        (Version::V2, _) => {
            return Err(format!(
                "FMI 2.0 has no standard binaries folder for {arch} {name} (only {fmi2_os}32 and {fmi2_os}64): use an FMI 3.0 FMU ({arch}-{fmi3_os})"
            ));
        }
        (Version::V3, _) => {
            return Err(format!(
                "FMI 3.0 defines no binaries folder for {arch} {name} (x86-{fmi3_os}, x86_64-{fmi3_os}, aarch64-{fmi3_os})"
            ));
        }
    };
    Ok(Platform { dir, ext })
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
        let plat = platform_for(std::env::consts::OS, std::env::consts::ARCH, md.version)
            .map_err(|msg| z.err(msg))?;
        let libname = plat.member(&md.model_identifier);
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
            lib: Some(lib),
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
    fn the_binaries_folder_follows_the_os_and_cpu() {
        let p = |os, arch, v| platform_for(os, arch, v).map(|p| p.member("M"));
        let ok = |s: &str| Ok(s.to_string());
        assert_eq!(
            p("linux", "x86_64", Version::V2),
            ok("binaries/linux64/M.so")
        );
        assert_eq!(
            p("linux", "x86_64", Version::V3),
            ok("binaries/x86_64-linux/M.so")
        );
        assert_eq!(
            p("linux", "aarch64", Version::V3),
            ok("binaries/aarch64-linux/M.so")
        );
        assert_eq!(
            p("windows", "x86_64", Version::V2),
            ok("binaries/win64/M.dll")
        );
        assert_eq!(p("windows", "x86", Version::V2), ok("binaries/win32/M.dll"));
        assert_eq!(
            p("windows", "x86_64", Version::V3),
            ok("binaries/x86_64-windows/M.dll")
        );
        assert_eq!(
            p("macos", "aarch64", Version::V3),
            ok("binaries/aarch64-darwin/M.dylib")
        );
        let e = p("linux", "aarch64", Version::V2).expect_err("FMI 2 names no aarch64 folder");
        assert!(
            e.contains("no standard binaries folder for aarch64 Linux"),
            "{e}"
        );
        let e = p("windows", "aarch64", Version::V2).expect_err("nor on Windows");
        assert!(e.contains("(only win32 and win64)"), "{e}");
        assert!(p("linux", "riscv64", Version::V3).is_err());
        assert!(p("freebsd", "x86_64", Version::V3).is_err());
    }
}
