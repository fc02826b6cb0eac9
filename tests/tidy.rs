//! Tidy tests: the invariants ARCHITECTURE.md states, checked on the source tree (as
//! rust-analyzer's tidy tests check its architecture doc), so that they cannot drift.
//!
//! - the core does no I/O and has no `unsafe`;
//! - every Rust file starts with a `//!` line, every Python module with a docstring;
//! - each safety refusal of the control loop is built in `rules.rs` only;
//! - no public type name is defined twice in product code;
//! - the code map of ARCHITECTURE.md lists every product source file, and names no file that
//!   is not there;
//! - no function of product code is longer than 120 lines, no Python module longer than 600;
//! - the paper's own names of the gains (b2, b1, b0) appear in ARCHITECTURE.md only;
//! - no client (the Python client and module, the web console) types the paper's step list:
//!   they ask the server (`Attitude.GetPaperSteps`) or the module (`tworotor-paper`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// Directories that hold no sources of ours: build output, installed packages, generated and
/// vendored code.
const SKIP_DIRS: [&str; 9] = [
    "target",
    "node_modules",
    ".git",
    ".venv",
    ".venv-bench",
    "dist",
    "gen",
    "_pb",
    "__pycache__",
];

/// Every file under `dir` (relative to the repository root) whose name ends with `ext`.
fn files(dir: &str, ext: &str) -> Vec<PathBuf> {
    fn walk(d: &Path, ext: &str, out: &mut Vec<PathBuf>) {
        let Ok(rd) = std::fs::read_dir(d) else {
            return;
        };
        let mut entries: Vec<_> = rd.filter_map(Result::ok).collect();
        entries.sort_by_key(|e| e.file_name());
        for e in entries {
            let p = e.path();
            let name = e.file_name().to_string_lossy().into_owned();
            if p.is_dir() {
                if !SKIP_DIRS.contains(&name.as_str()) && !name.starts_with(".venv") {
                    walk(&p, ext, out);
                }
            } else if name.ends_with(ext) {
                out.push(p);
            }
        }
    }
    let mut out = Vec::new();
    walk(&root().join(dir), ext, &mut out);
    out
}

fn rel(p: &Path) -> String {
    p.strip_prefix(root())
        .unwrap_or(p)
        .to_string_lossy()
        .replace('\\', "/")
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// The source directories of product code: every crate's `src/` (tests, benches, fuzz targets
/// and build scripts are not product code).
fn product_rust() -> Vec<PathBuf> {
    let mut v = Vec::new();
    for d in [
        "src",
        "crates",
        "fmu/src",
        "clients/python-native/src",
        "firmware",
    ] {
        v.extend(files(d, ".rs").into_iter().filter(|p| {
            let r = rel(p);
            r.contains("src/") && !r.ends_with("build.rs") && !r.contains("/tests/")
        }));
    }
    v
}

fn product_python() -> Vec<PathBuf> {
    let mut v = files("clients/python/tworotor_client", ".py");
    v.extend(files("clients/python-native/python", ".py"));
    v
}

/// The text of a Rust file up to its unit-test module (`#[cfg(test)]` followed by `mod`).
fn without_tests(src: &str) -> &str {
    let mut at = 0;
    while let Some(i) = src[at..].find("#[cfg(test)]") {
        let i = at + i;
        if src[i..]
            .trim_start_matches("#[cfg(test)]")
            .trim_start()
            .starts_with("mod ")
        {
            return &src[..i];
        }
        at = i + 1;
    }
    src
}

/// Rust source with comments, strings and char literals blanked to spaces (line breaks kept),
/// so that braces and keywords are the code's own.
fn code_only(src: &str) -> String {
    let b = src.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    let blank = |c: u8| if c == b'\n' { b'\n' } else { b' ' };
    while i < b.len() {
        let c = b[i];
        if c == b'/' && b.get(i + 1) == Some(&b'/') {
            while i < b.len() && b[i] != b'\n' {
                out.push(b' ');
                i += 1;
            }
        } else if c == b'/' && b.get(i + 1) == Some(&b'*') {
            let mut depth = 0;
            while i < b.len() {
                if b[i] == b'/' && b.get(i + 1) == Some(&b'*') {
                    depth += 1;
                    out.extend([b' ', b' ']);
                    i += 2;
                } else if b[i] == b'*' && b.get(i + 1) == Some(&b'/') {
                    depth -= 1;
                    out.extend([b' ', b' ']);
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    out.push(blank(b[i]));
                    i += 1;
                }
            }
        } else if c == b'r'
            && (b.get(i + 1) == Some(&b'"') || b.get(i + 1) == Some(&b'#'))
            && (i == 0 || !(b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_'))
        {
            // A raw string r"..." or r#"..."#.
            let mut j = i + 1;
            let mut hashes = 0;
            while b.get(j) == Some(&b'#') {
                hashes += 1;
                j += 1;
            }
            if b.get(j) != Some(&b'"') {
                out.push(c);
                i += 1;
                continue;
            }
            let close: Vec<u8> = std::iter::once(b'"')
                .chain(std::iter::repeat_n(b'#', hashes))
                .collect();
            out.extend(std::iter::repeat_n(b' ', j + 1 - i));
            i = j + 1;
            while i < b.len() && !b[i..].starts_with(&close) {
                out.push(blank(b[i]));
                i += 1;
            }
            out.extend(std::iter::repeat_n(b' ', close.len().min(b.len() - i)));
            i += close.len();
        } else if c == b'"' {
            out.push(b' ');
            i += 1;
            while i < b.len() && b[i] != b'"' {
                if b[i] == b'\\' {
                    out.push(b' ');
                    i += 1;
                }
                if i < b.len() {
                    out.push(blank(b[i]));
                    i += 1;
                }
            }
            out.push(b' ');
            i += 1;
        } else if c == b'\'' {
            // A char literal ('x', '\n', '\''), not a lifetime ('a).
            let end = if b.get(i + 1) == Some(&b'\\') {
                b[i + 2..]
                    .iter()
                    .position(|&x| x == b'\'')
                    .map(|k| i + 2 + k)
            } else if b.get(i + 2) == Some(&b'\'') {
                Some(i + 2)
            } else {
                None
            };
            match end {
                Some(e) => {
                    out.extend(std::iter::repeat_n(b' ', e + 1 - i));
                    i = e + 1;
                }
                None => {
                    out.push(c);
                    i += 1;
                }
            }
        } else {
            out.push(c);
            i += 1;
        }
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// (name, first line, lines) of every function with a body.
fn rust_functions(src: &str) -> Vec<(String, usize, usize)> {
    let code = code_only(src);
    let b = code.as_bytes();
    let mut out = Vec::new();
    let mut at = 0;
    while let Some(k) = code[at..].find("fn ") {
        let start = at + k;
        at = start + 3;
        if start > 0 && (b[start - 1].is_ascii_alphanumeric() || b[start - 1] == b'_') {
            continue;
        }
        let name: String = code[at..]
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect();
        if name.is_empty() {
            continue;
        }
        // The body's brace: the first `{` outside parentheses, unless a `;` ends a declaration.
        let (mut j, mut paren) = (at, 0i32);
        let body = loop {
            match b.get(j) {
                None => break None,
                Some(b'(') | Some(b'[') => paren += 1,
                Some(b')') | Some(b']') => paren -= 1,
                Some(b';') if paren == 0 => break None,
                Some(b'{') if paren == 0 => break Some(j),
                _ => {}
            }
            j += 1;
        };
        let Some(open) = body else {
            continue;
        };
        let mut depth = 0;
        let mut end = open;
        for (q, &c) in b.iter().enumerate().skip(open) {
            if c == b'{' {
                depth += 1;
            } else if c == b'}' {
                depth -= 1;
                if depth == 0 {
                    end = q;
                    break;
                }
            }
        }
        let l0 = code[..start].matches('\n').count() + 1;
        let l1 = code[..end].matches('\n').count() + 1;
        out.push((name, l0, l1 - l0 + 1));
    }
    out
}

/// (name, first line, lines) of every Python function: from its `def` to the last line more
/// indented than it (blank lines inside count).
fn python_functions(src: &str) -> Vec<(String, usize, usize)> {
    let lines: Vec<&str> = src.lines().collect();
    let indent = |l: &str| l.len() - l.trim_start().len();
    let mut out = Vec::new();
    for (i, l) in lines.iter().enumerate() {
        let t = l.trim_start();
        let Some(rest) = t
            .strip_prefix("def ")
            .or_else(|| t.strip_prefix("async def "))
        else {
            continue;
        };
        let name: String = rest
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect();
        let ind = indent(l);
        let mut last = i;
        for (j, m) in lines.iter().enumerate().skip(i + 1) {
            if m.trim().is_empty() {
                continue;
            }
            if indent(m) <= ind && !m.trim_start().starts_with(')') {
                break;
            }
            last = j;
        }
        out.push((name, i + 1, last - i + 1));
    }
    out
}

#[test]
fn the_core_does_no_io_and_has_no_unsafe() {
    let lib = read(&root().join("crates/tworotor-core/src/lib.rs"));
    assert!(
        lib.contains("#![forbid(unsafe_code)]"),
        "tworotor-core must forbid unsafe code"
    );
    let paper = read(&root().join("crates/tworotor-paper/src/lib.rs"));
    assert!(paper.contains("#![no_std]") && paper.contains("#![forbid(unsafe_code)]"));
    let banned = [
        "unsafe",
        "std::fs",
        "std::net",
        "std::process",
        "std::thread",
        "std::env",
        "std::io",
        "Instant",
        "SystemTime",
        "tokio",
        "println!",
        "eprintln!",
    ];
    let mut bad = Vec::new();
    for p in files("crates/tworotor-core/src", ".rs") {
        let code = code_only(without_tests(&read(&p)));
        // The attribute that forbids it names it too.
        let code = code.replace("#![forbid(unsafe_code)]", "");
        for w in banned {
            if code.contains(w) {
                bad.push(format!("{}: {w}", rel(&p)));
            }
        }
    }
    assert!(bad.is_empty(), "the core must do no I/O: {bad:#?}");
}

#[test]
fn every_rust_file_has_a_doc_line_and_every_python_module_a_docstring() {
    let mut bad = Vec::new();
    for d in [
        "src", "crates", "fmu", "clients", "firmware", "tests", "benches", "fuzz",
    ] {
        for p in files(d, ".rs") {
            if !read(&p).trim_start().starts_with("//!") {
                bad.push(rel(&p));
            }
        }
    }
    for p in product_python() {
        let s = read(&p);
        let t = s.trim_start();
        let t = t
            .strip_prefix("#!")
            .map_or(t, |r| r.split_once('\n').map_or("", |x| x.1));
        if !(t.trim_start().starts_with("\"\"\"") || s.trim().is_empty()) {
            bad.push(rel(&p));
        }
    }
    assert!(bad.is_empty(), "files without a doc line: {bad:#?}");
}

#[test]
fn each_safety_refusal_of_the_loop_is_built_in_rules_rs() {
    let mut bad = Vec::new();
    for p in files("crates/tworotor-server/src", ".rs") {
        let r = rel(&p);
        if r.ends_with("control_loop/rules.rs") {
            continue;
        }
        let code = code_only(without_tests(&read(&p)));
        for (i, l) in code.lines().enumerate() {
            let l = l.trim_start();
            // Matching on the variant (error.rs maps it to a status) is fine; building one is not.
            if l.contains("LoopError::Precondition(") && !l.contains("=>") {
                bad.push(format!("{r}:{}", i + 1));
            }
        }
    }
    assert!(
        bad.is_empty(),
        "a safety precondition built outside control_loop/rules.rs: {bad:#?}"
    );
    // And rules.rs holds the refusals the loop makes.
    let rules = read(&root().join("crates/tworotor-server/src/control_loop/rules.rs"));
    for f in [
        "fn setpoint",
        "fn sequence",
        "fn clear_estop",
        "fn exit_test",
        "fn direct_pwm",
        "fn thrust_test",
        "fn arm_lease",
        "fn arm_angle",
        "fn arm(",
        "fn motor_test",
        "fn calibrate",
    ] {
        assert!(rules.contains(f), "rules.rs has no {f}");
    }
}

#[test]
fn no_public_type_name_is_defined_twice() {
    let mut seen: BTreeMap<String, Vec<String>> = BTreeMap::new();
    for p in product_rust() {
        let src = read(&p);
        let code = code_only(without_tests(&src));
        for (i, l) in code.lines().enumerate() {
            let t = l.trim_start();
            let Some(rest) = t.strip_prefix("pub") else {
                continue;
            };
            let rest = match rest.strip_prefix('(') {
                Some(r) => r.split_once(')').map_or("", |x| x.1),
                None => rest,
            };
            let rest = rest.trim_start();
            for kw in ["struct ", "enum ", "trait ", "union ", "type "] {
                if let Some(r) = rest.strip_prefix(kw) {
                    let name: String = r
                        .chars()
                        .take_while(|c| c.is_alphanumeric() || *c == '_')
                        .collect();
                    if !name.is_empty() {
                        seen.entry(name)
                            .or_default()
                            .push(format!("{}:{}", rel(&p), i + 1));
                    }
                }
            }
        }
    }
    let twice: Vec<_> = seen.into_iter().filter(|(_, v)| v.len() > 1).collect();
    assert!(twice.is_empty(), "type names defined twice: {twice:#?}");
}

#[test]
fn architecture_md_lists_every_product_file_and_no_other() {
    let doc = read(&root().join("ARCHITECTURE.md"));
    // Every `….rs` the doc names exists (a name may be a path from the root or from a crate's
    // src/, or a bare file name).
    let all: Vec<String> = [
        "src", "crates", "fmu", "clients", "firmware", "tests", "benches", "fuzz",
    ]
    .iter()
    .flat_map(|d| files(d, ".rs"))
    .map(|p| rel(&p))
    .collect();
    let mut named = Vec::new();
    for chunk in doc.split('`').skip(1).step_by(2) {
        for tok in chunk.split([' ', ',', '(', ')']) {
            if tok.ends_with(".rs") && !tok.contains('*') {
                named.push(tok.to_string());
            }
        }
    }
    let missing: Vec<&String> = named
        .iter()
        .filter(|n| !all.iter().any(|f| f == *n || f.ends_with(&format!("/{n}"))))
        .collect();
    assert!(
        missing.is_empty(),
        "ARCHITECTURE.md names files that do not exist: {missing:#?}"
    );
    // Every product file is named: by its path from its crate's src/ (`master/run.rs`) or its
    // file name (in the section of its crate), a directory module by its directory
    // (`master/`).
    let mut unlisted = Vec::new();
    for p in product_rust() {
        let r = rel(&p);
        let in_src = r.rsplit_once("src/").map_or(r.as_str(), |x| x.1);
        let key = match in_src.strip_suffix("mod.rs") {
            Some(dir) => dir.to_string(),
            None => in_src.to_string(),
        };
        let file = in_src.rsplit('/').next().unwrap_or(in_src);
        let listed = doc.contains(&format!("`{key}`"))
            || doc.contains(&format!("`{file}`"))
            || doc.contains(&format!("`{r}`"))
            || matches!(file, "lib.rs" | "main.rs");
        if !listed {
            unlisted.push(r);
        }
    }
    assert!(
        unlisted.is_empty(),
        "product files that ARCHITECTURE.md's code map does not list: {unlisted:#?}"
    );
}

/// Functions and modules over the limits that another branch is shortening as this one lands
/// (so that both can merge): the RP2040 `main` (branch rp2040). Remove an entry when its
/// branch is merged.
const PENDING: [&str; 1] = ["firmware/rp2040/src/main.rs: main"];

#[test]
fn no_product_function_is_longer_than_120_lines_nor_a_python_module_than_600() {
    let mut bad = Vec::new();
    let pending = |s: &str| PENDING.iter().any(|p| s.starts_with(p));
    let (mut longest_rs, mut longest_py, mut longest_mod) =
        ((0, String::new()), (0, String::new()), (0, String::new()));
    for p in product_rust() {
        for (name, line, n) in rust_functions(without_tests(&read(&p))) {
            let what = format!("{}: {name}", rel(&p));
            if !pending(&what) && n > longest_rs.0 {
                longest_rs = (n, what.clone());
            }
            if n > 120 && !pending(&what) {
                bad.push(format!("{what} (line {line}): {n} lines"));
            }
        }
    }
    for p in product_python() {
        let src = read(&p);
        let n = src.lines().count();
        if n > longest_mod.0 {
            longest_mod = (n, rel(&p));
        }
        if n > 600 && !pending(&rel(&p)) {
            bad.push(format!("{}: {n} lines", rel(&p)));
        }
        for (name, line, n) in python_functions(&src) {
            let what = format!("{}: {name}", rel(&p));
            if n > longest_py.0 {
                longest_py = (n, what.clone());
            }
            if n > 120 && !pending(&what) {
                bad.push(format!("{what} (line {line}): {n} lines"));
            }
        }
    }
    // The longest ones, for the record (`cargo test --test tidy -- --nocapture`).
    eprintln!(
        "longest Rust function: {longest_rs:?}; longest Python function: {longest_py:?}; longest Python module: {longest_mod:?}"
    );
    assert!(bad.is_empty(), "over the limits: {bad:#?}");
}

#[test]
fn the_length_scanners_count_what_they_should() {
    // The scanners themselves, on inputs whose answers are known: braces in strings, chars and
    // comments do not count, a declaration without a body is no function.
    let src = "fn a() {\n    let s = \"}}\";\n    let c = '}';\n    // }\n}\nfn b();\nfn c(x: [u8; 2]) -> u8 {\n    x[0]\n}\n";
    let f = rust_functions(src);
    assert_eq!(f, vec![("a".to_string(), 1, 5), ("c".to_string(), 7, 3)]);
    let raw = "fn r() {\n    let s = r#\"{ \"quoted\" }\"#;\n}\n";
    assert_eq!(rust_functions(raw), vec![("r".to_string(), 1, 3)]);
    let py = "def f(a,\n      b):\n    x = 1\n\n    return x\n\n\ndef g():\n    pass\n";
    assert_eq!(
        python_functions(py),
        vec![("f".to_string(), 1, 5), ("g".to_string(), 8, 2)]
    );
    assert_eq!(without_tests("a\n#[cfg(test)]\nmod tests {}\n"), "a\n");
}

#[test]
fn the_papers_gain_names_appear_in_architecture_md_only() {
    // kd, kp, ki everywhere a user types or reads gains; the paper's b2, b1, b0 are mapped to
    // them once, in ARCHITECTURE.md's "How we read the paper".
    let mut bad = Vec::new();
    let word = |s: &str, w: &str| {
        s.match_indices(w).any(|(i, _)| {
            let before = s[..i].chars().next_back();
            let after = s[i + w.len()..].chars().next();
            !before.is_some_and(|c| c.is_alphanumeric() || c == '_')
                && !after.is_some_and(|c| c.is_alphanumeric() || c == '_')
        })
    };
    let mut sources = product_rust();
    sources.extend(product_python());
    sources.extend(files("proto", ".proto"));
    sources.extend(files("web/src", ".ts"));
    for p in sources {
        let s = read(&p);
        for w in ["b2", "b1", "b0"] {
            if word(&s, w) {
                bad.push(format!("{}: {w}", rel(&p)));
            }
        }
    }
    for f in ["README.md", "clients/python/README.md"] {
        let s = read(&root().join(f));
        for w in ["b2", "b1", "b0"] {
            if word(&s, w) {
                bad.push(format!("{f}: {w}"));
            }
        }
    }
    assert!(
        bad.is_empty(),
        "the paper's gain names outside ARCHITECTURE.md: {bad:#?}"
    );
    let arch = read(&root().join("ARCHITECTURE.md"));
    assert!(
        arch.contains("b2") && arch.contains("kd"),
        "ARCHITECTURE.md maps b2, b1, b0"
    );
}

/// The numbers written in `src`, in order, whatever is between them: `(0.0, 10.0), (-15, 10)`
/// and `{ thetaRefDeg: 0, holdS: 10 }, { thetaRefDeg: -15, ...` give 0, 10, -15, 10. A digit
/// inside a name (`u8`, `v1`) is not a number.
fn numbers(src: &str) -> Vec<f64> {
    let b = src.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        let starts = b[i].is_ascii_digit()
            && (i == 0
                || !(b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_' || b[i - 1] == b'.'));
        if !starts {
            i += 1;
            continue;
        }
        let neg = i > 0 && b[i - 1] == b'-';
        let start = i;
        while i < b.len() && (b[i].is_ascii_digit() || b[i] == b'.') {
            i += 1;
        }
        if let Ok(v) = src[start..i].trim_end_matches('.').parse::<f64>() {
            out.push(if neg { -v } else { v });
        }
    }
    out
}

/// Whether `seq` occurs in `nums` as consecutive numbers.
fn contains_run(nums: &[f64], seq: &[f64]) -> bool {
    nums.windows(seq.len()).any(|w| w == seq)
}

/// The paper's sequence as a client would type it: the (reference, hold) pairs, or the
/// references alone.
fn typed_paper_steps(src: &str) -> bool {
    let steps = tworotor_core::paper::STEPS;
    let pairs: Vec<f64> = steps.iter().flat_map(|s| [s.0, s.1]).collect();
    let refs: Vec<f64> = steps.iter().map(|s| s.0).collect();
    let nums = numbers(src);
    contains_run(&nums, &pairs) || contains_run(&nums, &refs)
}

#[test]
fn no_client_types_the_papers_step_list() {
    let mut sources = product_python();
    sources.extend(
        files("web/src", ".ts")
            .into_iter()
            .filter(|p| !rel(p).starts_with("web/src/gen")),
    );
    let bad: Vec<String> = sources
        .iter()
        .filter(|p| typed_paper_steps(&read(p)))
        .map(|p| rel(p))
        .collect();
    assert!(
        bad.is_empty(),
        "the paper's step list typed in a client: {bad:?}"
    );
}

#[test]
fn the_step_list_scanner_finds_the_list_however_it_is_written() {
    assert!(typed_paper_steps(
        "S = [(0.0, 10.0), (-15.0, 10.0), (0.0, 10.0), (15.0, 10.0), (0.0, 10.0)]"
    ));
    assert!(typed_paper_steps(
        "[{ thetaRefDeg: 0, holdS: 10 }, { thetaRefDeg: -15, holdS: 10 }, { thetaRefDeg: 0, holdS: 10 },\n { thetaRefDeg: 15, holdS: 10 }, { thetaRefDeg: 0, holdS: 10 }]"
    ));
    assert!(typed_paper_steps("# 0, -15, 0, 15, 0 deg, 10 s each"));
    assert!(!typed_paper_steps(
        "# the paper's sequence (0 -> -15 deg first), v1_15 u8"
    ));
    assert_eq!(numbers("x1 = -2.5, 3."), vec![-2.5, 3.0]);
}
