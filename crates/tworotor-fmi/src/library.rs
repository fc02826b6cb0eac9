//! An FMU on disk and in memory: unzipped into a temporary directory (removed on drop), its
//! binary loaded with libloading and every function the importer calls bound to its
//! `fmi-sys` type.

use super::{FmiError, ModelDescription, Version, parse_model_description};
use fmi_sys::fmi2::*;
use fmi_sys::fmi3::*;
use std::ffi::c_void;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

/// The FMI 2 functions the importer calls.
#[derive(Clone, Copy)]
pub(super) struct Fmi2 {
    pub instantiate: fmi2InstantiateTYPE,
    pub free: fmi2FreeInstanceTYPE,
    pub setup: fmi2SetupExperimentTYPE,
    pub enter_init: fmi2EnterInitializationModeTYPE,
    pub exit_init: fmi2ExitInitializationModeTYPE,
    pub terminate: fmi2TerminateTYPE,
    pub get_real: fmi2GetRealTYPE,
    pub get_integer: fmi2GetIntegerTYPE,
    pub get_boolean: fmi2GetBooleanTYPE,
    pub set_real: fmi2SetRealTYPE,
    pub set_integer: fmi2SetIntegerTYPE,
    pub set_boolean: fmi2SetBooleanTYPE,
    pub do_step: fmi2DoStepTYPE,
    pub get_string: fmi2GetStringTYPE,
    pub set_string: fmi2SetStringTYPE,
    pub get_real_status: fmi2GetRealStatusTYPE,
    pub get_boolean_status: fmi2GetBooleanStatusTYPE,
}

/// The FMI 3 functions the importer calls.
#[derive(Clone, Copy)]
pub(super) struct Fmi3 {
    pub instantiate: fmi3InstantiateCoSimulationTYPE,
    pub free: fmi3FreeInstanceTYPE,
    pub enter_init: fmi3EnterInitializationModeTYPE,
    pub exit_init: fmi3ExitInitializationModeTYPE,
    pub terminate: fmi3TerminateTYPE,
    pub get_f64: fmi3GetFloat64TYPE,
    pub get_i32: fmi3GetInt32TYPE,
    pub get_bool: fmi3GetBooleanTYPE,
    pub set_f64: fmi3SetFloat64TYPE,
    pub set_i32: fmi3SetInt32TYPE,
    pub set_bool: fmi3SetBooleanTYPE,
    pub do_step: fmi3DoStepTYPE,
    /// The other types' getters and setters: resolved if exported, and a missing one is named
    /// when a variable of its type is used.
    pub more: Fmi3More,
}

#[derive(Clone, Copy)]
pub(super) struct Fmi3More {
    pub get_f32: Option<fmi3GetFloat32TYPE>,
    pub set_f32: Option<fmi3SetFloat32TYPE>,
    pub get_i8: Option<fmi3GetInt8TYPE>,
    pub set_i8: Option<fmi3SetInt8TYPE>,
    pub get_u8: Option<fmi3GetUInt8TYPE>,
    pub set_u8: Option<fmi3SetUInt8TYPE>,
    pub get_i16: Option<fmi3GetInt16TYPE>,
    pub set_i16: Option<fmi3SetInt16TYPE>,
    pub get_u16: Option<fmi3GetUInt16TYPE>,
    pub set_u16: Option<fmi3SetUInt16TYPE>,
    pub get_u32: Option<fmi3GetUInt32TYPE>,
    pub set_u32: Option<fmi3SetUInt32TYPE>,
    pub get_i64: Option<fmi3GetInt64TYPE>,
    pub set_i64: Option<fmi3SetInt64TYPE>,
    pub get_u64: Option<fmi3GetUInt64TYPE>,
    pub set_u64: Option<fmi3SetUInt64TYPE>,
    pub get_string: Option<fmi3GetStringTYPE>,
    pub set_string: Option<fmi3SetStringTYPE>,
    pub get_binary: Option<fmi3GetBinaryTYPE>,
    pub set_binary: Option<fmi3SetBinaryTYPE>,
}

#[derive(Clone, Copy)]
pub(super) enum Api {
    V2(Fmi2),
    V3(Fmi3),
}

/// Every function of the FMI 2.0 co-simulation API (the common functions and the CS ones).
pub const FMI2_FUNCTIONS: [&str; 34] = [
    "fmi2GetTypesPlatform",
    "fmi2GetVersion",
    "fmi2SetDebugLogging",
    "fmi2Instantiate",
    "fmi2FreeInstance",
    "fmi2SetupExperiment",
    "fmi2EnterInitializationMode",
    "fmi2ExitInitializationMode",
    "fmi2Terminate",
    "fmi2Reset",
    "fmi2GetReal",
    "fmi2GetInteger",
    "fmi2GetBoolean",
    "fmi2GetString",
    "fmi2SetReal",
    "fmi2SetInteger",
    "fmi2SetBoolean",
    "fmi2SetString",
    "fmi2GetFMUstate",
    "fmi2SetFMUstate",
    "fmi2FreeFMUstate",
    "fmi2SerializedFMUstateSize",
    "fmi2SerializeFMUstate",
    "fmi2DeSerializeFMUstate",
    "fmi2GetDirectionalDerivative",
    "fmi2SetRealInputDerivatives",
    "fmi2GetRealOutputDerivatives",
    "fmi2DoStep",
    "fmi2CancelStep",
    "fmi2GetStatus",
    "fmi2GetRealStatus",
    "fmi2GetIntegerStatus",
    "fmi2GetBooleanStatus",
    "fmi2GetStringStatus",
];

/// The FMI 3.0 functions a co-simulation FMU must export for this importer.
pub const FMI3_FUNCTIONS: [&str; 24] = [
    "fmi3GetVersion",
    "fmi3SetDebugLogging",
    "fmi3InstantiateCoSimulation",
    "fmi3FreeInstance",
    "fmi3EnterInitializationMode",
    "fmi3ExitInitializationMode",
    "fmi3Terminate",
    "fmi3Reset",
    "fmi3GetFloat64",
    "fmi3GetInt32",
    "fmi3GetBoolean",
    "fmi3SetFloat64",
    "fmi3SetInt32",
    "fmi3SetBoolean",
    "fmi3GetFMUState",
    "fmi3SetFMUState",
    "fmi3FreeFMUState",
    "fmi3SerializedFMUStateSize",
    "fmi3SerializeFMUState",
    "fmi3DeserializeFMUState",
    "fmi3DoStep",
    "fmi3EnterEventMode",
    "fmi3EnterStepMode",
    "fmi3GetOutputDerivatives",
];

/// A loaded FMU: its description, its unpacked directory (removed on drop) and its library.
pub struct Fmu {
    /// The parsed model description.
    pub md: ModelDescription,
    /// Where the .fmu came from.
    pub path: PathBuf,
    pub(super) api: Api,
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

/// Extracts a zip archive into a fresh directory under the system temp dir.
pub fn unzip(path: &Path) -> Result<PathBuf, FmiError> {
    let file_err = |msg: String| FmiError::File {
        path: path.to_path_buf(),
        msg,
    };
    let f = std::fs::File::open(path).map_err(|e| file_err(e.to_string()))?;
    let mut z =
        zip::ZipArchive::new(f).map_err(|e| file_err(format!("not a valid zip archive: {e}")))?;
    let dir = std::env::temp_dir().join(format!(
        "tworotor-fmu-{}-{}",
        std::process::id(),
        UNIQUE.fetch_add(1, Ordering::Relaxed)
    ));
    if let Err(e) = z.extract(&dir) {
        let _ = std::fs::remove_dir_all(&dir);
        return Err(file_err(format!("cannot extract: {e}")));
    }
    Ok(dir)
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
    /// The binary's path inside the FMU, for messages.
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
    /// Unzips and loads an FMU (FMI 2.0 or 3.0 co-simulation).
    pub fn load(path: &Path) -> Result<Arc<Fmu>, FmiError> {
        let dir = unzip(path)?;
        let r = Self::load_from(path, &dir);
        if r.is_err() {
            let _ = std::fs::remove_dir_all(&dir);
        }
        r
    }

    fn load_from(path: &Path, dir: &Path) -> Result<Arc<Fmu>, FmiError> {
        let md_path = dir.join("modelDescription.xml");
        let xml = std::fs::read_to_string(&md_path).map_err(|e| FmiError::File {
            path: path.to_path_buf(),
            msg: format!("no readable modelDescription.xml: {e}"),
        })?;
        let md = parse_model_description(&xml, path)?;
        let plat = platform_for(std::env::consts::OS, std::env::consts::ARCH, md.version).map_err(
            |msg| FmiError::File {
                path: path.to_path_buf(),
                msg,
            },
        )?;
        let lib_path = dir
            .join("binaries")
            .join(&plat.dir)
            .join(format!("{}.{}", md.model_identifier, plat.ext));
        if !lib_path.is_file() {
            let have: Vec<String> = std::fs::read_dir(dir.join("binaries"))
                .map(|rd| {
                    rd.filter_map(|e| e.ok().map(|e| e.file_name().to_string_lossy().into_owned()))
                        .collect()
                })
                .unwrap_or_default();
            return Err(FmiError::Platform {
                path: path.to_path_buf(),
                want: plat.member(&md.model_identifier),
                have: have.join(", "),
            });
        }
        // SAFETY: loading a shared library runs its initializers; an FMU's binary is code the
        // user chose to run, as with any FMI tool.
        let lib = unsafe { libloading::Library::new(&lib_path) }.map_err(|e| FmiError::File {
            path: path.to_path_buf(),
            msg: format!("cannot load {}: {e}", lib_path.display()),
        })?;
        let libname = plat.member(&md.model_identifier);
        let missing = |func: &str| FmiError::MissingFunction {
            path: path.to_path_buf(),
            lib: libname.clone(),
            func: func.to_string(),
        };
        let names: &[&str] = match md.version {
            Version::V2 => &FMI2_FUNCTIONS,
            Version::V3 => &FMI3_FUNCTIONS,
        };
        for n in names {
            // SAFETY: only checks that the symbol exists; it is not called through this type.
            unsafe { lib.get::<*const c_void>(n.as_bytes()) }.map_err(|_| missing(n))?;
        }
        macro_rules! sym {
            ($name:literal) => {
                // SAFETY: the symbol is the standard's function of that name, whose C type is the
                // field's type (FMI 2.0 / 3.0 headers); the Library outlives every use (held
                // by this Fmu, which every Instance keeps alive).
                *unsafe { lib.get($name.as_bytes()) }.map_err(|_| missing($name))?
            };
        }
        macro_rules! opt {
            ($name:literal) => {
                // SAFETY: as for sym!: the standard's function of that name and C type.
                unsafe { lib.get($name.as_bytes()) }.ok().map(|f| *f)
            };
        }
        let api = match md.version {
            Version::V2 => Api::V2(Fmi2 {
                instantiate: sym!("fmi2Instantiate"),
                free: sym!("fmi2FreeInstance"),
                setup: sym!("fmi2SetupExperiment"),
                enter_init: sym!("fmi2EnterInitializationMode"),
                exit_init: sym!("fmi2ExitInitializationMode"),
                terminate: sym!("fmi2Terminate"),
                get_real: sym!("fmi2GetReal"),
                get_integer: sym!("fmi2GetInteger"),
                get_boolean: sym!("fmi2GetBoolean"),
                set_real: sym!("fmi2SetReal"),
                set_integer: sym!("fmi2SetInteger"),
                set_boolean: sym!("fmi2SetBoolean"),
                do_step: sym!("fmi2DoStep"),
                get_string: sym!("fmi2GetString"),
                set_string: sym!("fmi2SetString"),
                get_real_status: sym!("fmi2GetRealStatus"),
                get_boolean_status: sym!("fmi2GetBooleanStatus"),
            }),
            Version::V3 => Api::V3(Fmi3 {
                instantiate: sym!("fmi3InstantiateCoSimulation"),
                free: sym!("fmi3FreeInstance"),
                enter_init: sym!("fmi3EnterInitializationMode"),
                exit_init: sym!("fmi3ExitInitializationMode"),
                terminate: sym!("fmi3Terminate"),
                get_f64: sym!("fmi3GetFloat64"),
                get_i32: sym!("fmi3GetInt32"),
                get_bool: sym!("fmi3GetBoolean"),
                set_f64: sym!("fmi3SetFloat64"),
                set_i32: sym!("fmi3SetInt32"),
                set_bool: sym!("fmi3SetBoolean"),
                do_step: sym!("fmi3DoStep"),
                more: Fmi3More {
                    get_f32: opt!("fmi3GetFloat32"),
                    set_f32: opt!("fmi3SetFloat32"),
                    get_i8: opt!("fmi3GetInt8"),
                    set_i8: opt!("fmi3SetInt8"),
                    get_u8: opt!("fmi3GetUInt8"),
                    set_u8: opt!("fmi3SetUInt8"),
                    get_i16: opt!("fmi3GetInt16"),
                    set_i16: opt!("fmi3SetInt16"),
                    get_u16: opt!("fmi3GetUInt16"),
                    set_u16: opt!("fmi3SetUInt16"),
                    get_u32: opt!("fmi3GetUInt32"),
                    set_u32: opt!("fmi3SetUInt32"),
                    get_i64: opt!("fmi3GetInt64"),
                    set_i64: opt!("fmi3SetInt64"),
                    get_u64: opt!("fmi3GetUInt64"),
                    set_u64: opt!("fmi3SetUInt64"),
                    get_string: opt!("fmi3GetString"),
                    set_string: opt!("fmi3SetString"),
                    get_binary: opt!("fmi3GetBinary"),
                    set_binary: opt!("fmi3SetBinary"),
                },
            }),
        };
        Ok(Arc::new(Fmu {
            md,
            path: path.to_path_buf(),
            api,
            lib: Some(lib),
            dir: dir.to_path_buf(),
        }))
    }

    /// The unpacked directory.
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
