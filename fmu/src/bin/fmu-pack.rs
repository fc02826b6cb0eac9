//! `cargo fmu`: builds the FMU binary once per FMI version and packs
//! target/fmu/fmi2/{TwoRotorController,TwoRotorPlant}.fmu, the same under target/fmu/fmi3/, and
//! target/fmu/TwoRotorLoop.ssp (the two FMI 2 FMUs in a closed loop).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};
use tworotor_fmu::vars::{Fmi, Kind, documentation, model_description};

fn target_dir() -> PathBuf {
    if let Ok(d) = std::env::var("CARGO_TARGET_DIR") {
        return PathBuf::from(d);
    }
    // target/release/fmu-pack -> target
    std::env::current_exe()
        .ok()
        .and_then(|p| p.parent().and_then(Path::parent).map(Path::to_path_buf))
        .unwrap_or_else(|| PathBuf::from("target"))
}

fn build(fmi: Fmi, target: &Path) -> Result<Vec<u8>, String> {
    let feature = match fmi {
        Fmi::V2 => "fmi2",
        Fmi::V3 => "fmi3",
    };
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let st = Command::new(cargo)
        .args([
            "build",
            "-q",
            "--release",
            "-p",
            "tworotor-fmu",
            "--lib",
            "--features",
            feature,
        ])
        .status()
        .map_err(|e| format!("cannot run cargo: {e}"))?;
    if !st.success() {
        return Err(format!("cargo build --features {feature} failed"));
    }
    let so = target.join("release").join("libtworotor_fmu.so");
    std::fs::read(&so).map_err(|e| format!("{}: {e}", so.display()))
}

fn zip(path: &Path, files: &[(String, Vec<u8>)]) -> Result<(), String> {
    let err = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
    let f = std::fs::File::create(path).map_err(|e| err(&e))?;
    let mut z = zip::ZipWriter::new(f);
    let opt = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated)
        .unix_permissions(0o644);
    // The binary is stored, not deflated: unpacking it is then a copy, which is most of a
    // master's start-up (the FMU grows from about 320 KB to 800 KB).
    let stored = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Stored)
        .unix_permissions(0o755);
    for (name, data) in files {
        let o = if name.starts_with("binaries/") {
            stored
        } else {
            opt
        };
        z.start_file(name.as_str(), o).map_err(|e| err(&e))?;
        z.write_all(data).map_err(|e| err(&e))?;
    }
    z.finish().map_err(|e| err(&e))?;
    Ok(())
}

fn ssd() -> String {
    let conn = |c: &str, kind: &str| {
        format!(r#"          <ssd:Connector name="{c}" kind="{kind}"><ssc:Real/></ssd:Connector>"#)
    };
    let mut s = String::from(
        r#"<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" version="1.0" name="TwoRotorLoop">
  <ssd:System name="TwoRotorLoop" description="TwoRotorController and TwoRotorPlant in a closed loop (the paper's Fig. 4)">
    <ssd:Connectors>
      <ssd:Connector name="theta_ref" kind="input"><ssc:Real/></ssd:Connector>
    </ssd:Connectors>
    <ssd:Elements>
      <ssd:Component name="controller" type="application/x-fmu-sharedlibrary" source="resources/TwoRotorController.fmu">
        <ssd:Connectors>
"#,
    );
    for (c, k) in [
        ("theta_ref", "input"),
        ("y_a", "input"),
        ("y_g", "input"),
        ("u_R", "output"),
        ("u_L", "output"),
        ("theta_hat", "output"),
    ] {
        s.push_str(&conn(c, k));
        s.push('\n');
    }
    s.push_str(
        r#"        </ssd:Connectors>
      </ssd:Component>
      <ssd:Component name="plant" type="application/x-fmu-sharedlibrary" source="resources/TwoRotorPlant.fmu">
        <ssd:Connectors>
"#,
    );
    for (c, k) in [
        ("u_R", "input"),
        ("u_L", "input"),
        ("theta", "output"),
        ("y_a", "output"),
        ("y_g", "output"),
    ] {
        s.push_str(&conn(c, k));
        s.push('\n');
    }
    s.push_str("        </ssd:Connectors>\n      </ssd:Component>\n    </ssd:Elements>\n    <ssd:Connections>\n");
    // The system's own input drives the reference.
    s.push_str("      <ssd:Connection startConnector=\"theta_ref\" endElement=\"controller\" endConnector=\"theta_ref\"/>\n");
    for (a, ac, b, bc) in [
        ("controller", "u_R", "plant", "u_R"),
        ("controller", "u_L", "plant", "u_L"),
        ("plant", "y_a", "controller", "y_a"),
        ("plant", "y_g", "controller", "y_g"),
    ] {
        s.push_str(&format!(
            r#"      <ssd:Connection startElement="{a}" startConnector="{ac}" endElement="{b}" endConnector="{bc}"/>
"#
        ));
    }
    s.push_str("    </ssd:Connections>\n  </ssd:System>\n  <ssd:DefaultExperiment startTime=\"0\" stopTime=\"10\"/>\n</ssd:SystemStructureDescription>\n");
    s
}

fn run() -> Result<(), String> {
    let target = target_dir();
    let out = target.join("fmu");
    let mut fmi2_fmus = Vec::new();
    for fmi in [Fmi::V2, Fmi::V3] {
        let so = build(fmi, &target)?;
        let (dir, platform) = match fmi {
            Fmi::V2 => ("fmi2", "linux64"),
            Fmi::V3 => ("fmi3", "x86_64-linux"),
        };
        let d = out.join(dir);
        std::fs::create_dir_all(&d).map_err(|e| format!("{}: {e}", d.display()))?;
        for kind in Kind::ALL {
            let files = vec![
                (
                    "modelDescription.xml".to_string(),
                    model_description(kind, fmi).into_bytes(),
                ),
                (format!("binaries/{platform}/{}.so", kind.id()), so.clone()),
                (
                    "documentation/index.html".to_string(),
                    documentation(kind, fmi).into_bytes(),
                ),
            ];
            let path = d.join(format!("{}.fmu", kind.id()));
            zip(&path, &files)?;
            println!("{}", path.display());
            if fmi == Fmi::V2 {
                let bytes = std::fs::read(&path).map_err(|e| format!("{}: {e}", path.display()))?;
                fmi2_fmus.push((format!("resources/{}.fmu", kind.id()), bytes));
            }
        }
    }
    let mut files = vec![("SystemStructure.ssd".to_string(), ssd().into_bytes())];
    files.extend(fmi2_fmus);
    let ssp = out.join("TwoRotorLoop.ssp");
    zip(&ssp, &files)?;
    println!("{}", ssp.display());
    Ok(())
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("cargo fmu: error: {e}");
            ExitCode::FAILURE
        }
    }
}
