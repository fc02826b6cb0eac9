//! The users file (`serve --users FILE`; `tworotor user add` writes it): each user a name, a
//! role and one credential, either a token kept only as its SHA-256 or a TLS client
//! certificate's subject. Parsing (every error names the file and the entry), new tokens, adding
//! and removing users (written atomically), and the [`Directory`] that `auth` looks callers up
//! in and that a reload replaces.
//!
//! Why SHA-256 and not a password hash: the tokens are machine-made, 256 random bits, so a
//! stolen file gives nothing to guess at; a deliberately slow hash would cost tens of
//! milliseconds on every call, the emergency stop's included.

use super::roles::Role;
use sha2::{Digest, Sha256};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use subtle::ConstantTimeEq;
use tokio::sync::watch;

/// What every token `tworotor user add` makes starts with (so that a leaked one is easy to
/// recognise in a log or a repository).
pub const TOKEN_PREFIX: &str = "tr1_";

/// Random bytes in a token: 256 bits.
const TOKEN_BYTES: usize = 32;

/// The name the single `--token-file` token is known by (one admin).
pub const TOKEN_FILE_USER: &str = "admin";

/// The longest user name.
const MAX_NAME: usize = 64;

/// One user as the file holds it.
#[derive(Debug, Clone, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct User {
    pub name: String,
    pub role: Role,
    /// The SHA-256 of the user's token, 64 lower-case hex digits.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub token_sha256: Option<String>,
    /// A TLS client certificate's subject (RFC 4514, as `openssl x509 -noout -subject
    /// -nameopt RFC2253` prints it), with `serve --tls-client-ca`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cert_subject: Option<String>,
}

/// The file: a list of `[[user]]` tables.
#[derive(Debug, Default, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
struct FileFormat {
    #[serde(default)]
    user: Vec<User>,
}

/// A user with the decoded hash of its token.
#[derive(Debug, Clone, PartialEq)]
struct Known {
    user: User,
    hash: Option<[u8; 32]>,
}

/// A checked set of users: unique names, unique credentials.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Users {
    known: Vec<Known>,
}

/// The credential of a user being added.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum NewCredential {
    /// A new token, generated and printed once.
    Token,
    /// A TLS client certificate's subject.
    Subject(String),
}

/// What a reload changed.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Reloaded {
    pub users: usize,
    pub added: Vec<String>,
    pub removed: Vec<String>,
    /// Users whose role or credential changed (their calls end, as a removed user's do).
    pub changed: Vec<String>,
}

impl std::fmt::Display for Reloaded {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let list = |v: &[String]| {
            if v.is_empty() {
                "none".to_string()
            } else {
                v.join(", ")
            }
        };
        write!(
            f,
            "{} users (added: {}; removed: {}; changed: {})",
            self.users,
            list(&self.added),
            list(&self.removed),
            list(&self.changed)
        )
    }
}

/// The SHA-256 of a token.
fn digest(token: &str) -> [u8; 32] {
    Sha256::digest(token.as_bytes()).into()
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn unhex(s: &str) -> Option<[u8; 32]> {
    if s.len() != 64 || !s.bytes().all(|c| matches!(c, b'0'..=b'9' | b'a'..=b'f')) {
        return None;
    }
    let mut out = [0u8; 32];
    for (i, o) in out.iter_mut().enumerate() {
        *o = u8::from_str_radix(&s[2 * i..2 * i + 2], 16).ok()?;
    }
    Some(out)
}

/// The hex SHA-256 of a token, as the file stores it.
pub fn token_hash(token: &str) -> String {
    hex(&digest(token))
}

/// A new token: [`TOKEN_PREFIX`] and 256 bits from the operating system's random source, in hex.
pub fn new_token() -> Result<String, String> {
    let mut b = [0u8; TOKEN_BYTES];
    getrandom::fill(&mut b).map_err(|e| format!("no random numbers from the system: {e}"))?;
    Ok(format!("{TOKEN_PREFIX}{}", hex(&b)))
}

/// Checks a user name: 1 to 64 of `A-Z a-z 0-9 . _ @ -` (safe in messages, logs and TOML).
pub fn check_name(name: &str) -> Result<(), String> {
    let ok = !name.is_empty()
        && name.len() <= MAX_NAME
        && name
            .bytes()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, b'.' | b'_' | b'@' | b'-'));
    if ok {
        Ok(())
    } else {
        Err(format!(
            "user name '{name}': must be 1 to {MAX_NAME} of the characters A-Z a-z 0-9 . _ @ -"
        ))
    }
}

impl Users {
    /// Checks a list of users; `origin` (the file) starts every error.
    fn check(list: Vec<User>, origin: &str) -> Result<Users, String> {
        let mut known: Vec<Known> = Vec::with_capacity(list.len());
        for (i, u) in list.into_iter().enumerate() {
            let at = format!("{origin}: user {} ('{}')", i + 1, u.name);
            check_name(&u.name).map_err(|e| format!("{at}: {e}"))?;
            if known.iter().any(|k| k.user.name == u.name) {
                return Err(format!("{at}: the name is given twice"));
            }
            let hash = match (&u.token_sha256, &u.cert_subject) {
                (Some(h), None) => Some(unhex(h).ok_or_else(|| {
                    format!(
                        "{at}: token_sha256 must be 64 lower-case hex digits (the SHA-256 of the token)"
                    )
                })?),
                (None, Some(s)) => {
                    if s.trim().is_empty() || s.len() > 1024 {
                        return Err(format!(
                            "{at}: cert_subject must be a certificate subject such as 'CN=alice,O=Lab'"
                        ));
                    }
                    if known
                        .iter()
                        .any(|k| k.user.cert_subject.as_deref() == Some(s))
                    {
                        return Err(format!("{at}: another user has the cert_subject '{s}'"));
                    }
                    None
                }
                _ => {
                    return Err(format!(
                        "{at}: give exactly one credential, token_sha256 or cert_subject"
                    ));
                }
            };
            if let Some(h) = hash
                && known.iter().any(|k| k.hash == Some(h))
            {
                return Err(format!("{at}: another user has the same token"));
            }
            known.push(Known { user: u, hash });
        }
        Ok(Users { known })
    }

    /// Parses the text of a users file.
    pub fn parse(text: &str, origin: &str) -> Result<Users, String> {
        let f: FileFormat = toml::from_str(text).map_err(|e| {
            format!(
                "{origin}: not a users file: {}",
                e.to_string().trim_end().replace('\n', " ")
            )
        })?;
        Users::check(f.user, origin)
    }

    /// Reads a users file.
    pub fn load(path: &Path) -> Result<Users, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        Users::parse(&text, &path.display().to_string())
    }

    /// The single `--token-file` token as one admin.
    pub fn single_token(token: &str) -> Users {
        Users {
            known: vec![Known {
                user: User {
                    name: TOKEN_FILE_USER.into(),
                    role: Role::Admin,
                    token_sha256: Some(token_hash(token)),
                    cert_subject: None,
                },
                hash: Some(digest(token)),
            }],
        }
    }

    /// The user whose token this is. The hash is compared with every user's in constant time
    /// (no early exit), so the time says nothing about how close a guess came.
    pub fn by_token(&self, token: &str) -> Option<&User> {
        if token.is_empty() {
            return None;
        }
        let h = digest(token);
        let mut found = None;
        for k in &self.known {
            if let Some(kh) = &k.hash
                && bool::from(kh.ct_eq(&h))
            {
                found = Some(&k.user);
            }
        }
        found
    }

    /// The user with this certificate subject.
    pub fn by_subject(&self, subject: &str) -> Option<&User> {
        self.known
            .iter()
            .map(|k| &k.user)
            .find(|u| u.cert_subject.as_deref() == Some(subject))
    }

    /// Whether `u` is still one of these users, unchanged.
    pub fn contains(&self, u: &User) -> bool {
        self.known.iter().any(|k| &k.user == u)
    }

    /// The users, in file order.
    pub fn iter(&self) -> impl Iterator<Item = &User> {
        self.known.iter().map(|k| &k.user)
    }

    pub fn len(&self) -> usize {
        self.known.len()
    }

    pub fn is_empty(&self) -> bool {
        self.known.is_empty()
    }

    /// What changed from `self` to `new`.
    fn diff(&self, new: &Users) -> Reloaded {
        let find = |us: &Users, n: &str| us.iter().find(|u| u.name == n).cloned();
        let mut r = Reloaded {
            users: new.len(),
            ..Default::default()
        };
        for u in self.iter() {
            match find(new, &u.name) {
                None => r.removed.push(u.name.clone()),
                Some(n) if &n != u => r.changed.push(u.name.clone()),
                Some(_) => {}
            }
        }
        for u in new.iter() {
            if find(self, &u.name).is_none() {
                r.added.push(u.name.clone());
            }
        }
        r
    }
}

/// The comment a new users file starts with.
const HEADER: &str = "\
# tworotor users (tworotor serve --users FILE). Each [[user]] has a name, a role (observer,
# operator or admin) and one credential: token_sha256, the SHA-256 of a token that
# `tworotor user add` printed once (the token itself is not kept), or cert_subject, a TLS client
# certificate's subject as `openssl x509 -noout -subject -nameopt RFC2253` prints it (with
# serve --tls-client-ca). A running server re-reads this file on SIGHUP and when it changes.
";

/// Writes `text` to `path` atomically (a temporary file beside it, then a rename), readable by
/// its owner only when it is new, with the old file's permissions otherwise.
fn write_atomic(path: &Path, text: &str) -> Result<(), String> {
    let err = |e: std::io::Error| format!("{}: {e}", path.display());
    let tmp = path.with_file_name(format!(
        ".{}.tmp-{}",
        path.file_name().and_then(|n| n.to_str()).unwrap_or("users"),
        std::process::id()
    ));
    let mut o = std::fs::OpenOptions::new();
    o.write(true).create(true).truncate(true);
    // On Windows the new file inherits its directory's ACL (no mode bits to set).
    #[cfg(unix)]
    {
        use std::os::unix::fs::{OpenOptionsExt, PermissionsExt};
        o.mode(std::fs::metadata(path).map_or(0o600, |m| m.permissions().mode() & 0o777));
    }
    let mut f = o.open(&tmp).map_err(err)?;
    let r = f
        .write_all(text.as_bytes())
        .and_then(|()| f.sync_all())
        .and_then(|()| std::fs::rename(&tmp, path));
    if r.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    r.map_err(err)
}

/// Adds a user to the users file at `path` (creating it), checked as `serve` checks it; returns
/// the new token, if one was made. The file's text is kept as it is (comments too); the new
/// `[[user]]` table is appended.
pub fn add(
    path: &Path,
    name: &str,
    role: Role,
    cred: NewCredential,
) -> Result<Option<String>, String> {
    check_name(name)?;
    let old = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => HEADER.to_string(),
        Err(e) => return Err(format!("{}: {e}", path.display())),
    };
    let origin = path.display().to_string();
    let users = Users::parse(&old, &origin)?;
    if users.iter().any(|u| u.name == name) {
        return Err(format!(
            "{origin}: a user '{name}' exists already (remove it first with `tworotor user remove`)"
        ));
    }
    let (line, token) = match cred {
        NewCredential::Token => {
            let t = new_token()?;
            (format!("token_sha256 = \"{}\"", token_hash(&t)), Some(t))
        }
        NewCredential::Subject(s) => (format!("cert_subject = {}", toml::Value::String(s)), None),
    };
    let mut text = old;
    if !text.is_empty() && !text.ends_with('\n') {
        text.push('\n');
    }
    text.push_str(&format!(
        "\n[[user]]\nname = \"{name}\"\nrole = \"{role}\"\n{line}\n"
    ));
    Users::parse(&text, &origin)?;
    write_atomic(path, &text)?;
    Ok(token)
}

/// Removes a user from the users file (rewritten in full: comments other than the header are
/// not kept).
pub fn remove(path: &Path, name: &str) -> Result<(), String> {
    let users = Users::load(path)?;
    if !users.iter().any(|u| u.name == name) {
        return Err(format!("{}: no user '{name}'", path.display()));
    }
    let f = FileFormat {
        user: users.iter().filter(|u| u.name != name).cloned().collect(),
    };
    let body = toml::to_string(&f).map_err(|e| format!("{}: {e}", path.display()))?;
    write_atomic(path, &format!("{HEADER}\n{body}"))
}

/// The users calls are checked against, replaced whole by a reload; callers watch it to end
/// their calls when their user goes.
#[derive(Debug)]
pub struct Directory {
    /// Whether callers must authenticate at all (no: a loopback server without --users or
    /// --token-file, where every caller is admin).
    enabled: bool,
    /// The users file that a reload re-reads.
    path: Option<PathBuf>,
    current: watch::Sender<Arc<Users>>,
}

impl Directory {
    fn with(enabled: bool, path: Option<PathBuf>, users: Users) -> Directory {
        Directory {
            enabled,
            path,
            current: watch::Sender::new(Arc::new(users)),
        }
    }

    /// No authentication.
    pub fn open() -> Directory {
        Directory::with(false, None, Users::default())
    }

    /// A fixed set of users (the `--token-file` admin).
    pub fn fixed(users: Users) -> Directory {
        Directory::with(true, None, users)
    }

    /// The users of a file, which [`Directory::reload`] re-reads.
    pub fn file(path: &Path) -> Result<Directory, String> {
        let users = Users::load(path)?;
        Ok(Directory::with(true, Some(path.to_path_buf()), users))
    }

    pub fn enabled(&self) -> bool {
        self.enabled
    }

    pub fn path(&self) -> Option<&Path> {
        self.path.as_deref()
    }

    /// The users now.
    pub fn current(&self) -> Arc<Users> {
        self.current.borrow().clone()
    }

    /// A receiver that sees every replacement.
    pub fn watch(&self) -> watch::Receiver<Arc<Users>> {
        self.current.subscribe()
    }

    /// Re-reads the users file. A file that does not read or check is refused and the users in
    /// force stay; otherwise they are replaced, and every caller whose user went or changed
    /// sees it at once (through [`Directory::watch`]).
    pub fn reload(&self) -> Result<Reloaded, String> {
        let path = self
            .path
            .as_deref()
            .ok_or_else(|| "the server has no users file to reload (serve --users)".to_string())?;
        let new = Users::load(path)?;
        let diff = self.current().diff(&new);
        self.current.send_replace(Arc::new(new));
        Ok(diff)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file(body: &str) -> Result<Users, String> {
        Users::parse(body, "users.toml")
    }

    fn user(name: &str, role: &str, token: &str) -> String {
        format!(
            "[[user]]\nname = \"{name}\"\nrole = \"{role}\"\ntoken_sha256 = \"{}\"\n",
            token_hash(token)
        )
    }

    #[test]
    fn tokens_are_found_by_their_hash_only() {
        let u = file(&(user("alice", "operator", "tok-a") + &user("bob", "observer", "tok-b")))
            .expect("parses");
        assert_eq!(u.len(), 2);
        assert_eq!(u.by_token("tok-a").map(|u| u.name.as_str()), Some("alice"));
        assert_eq!(u.by_token("tok-b").map(|u| u.role), Some(Role::Observer));
        assert!(u.by_token("tok-").is_none());
        assert!(u.by_token("").is_none());
        // The file holds the SHA-256 (checked against an independent value: sha256("abc")).
        assert_eq!(
            token_hash("abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }

    #[test]
    fn new_tokens_have_256_random_bits() {
        let a = new_token().expect("token");
        let b = new_token().expect("token");
        assert_ne!(a, b);
        assert!(a.starts_with(TOKEN_PREFIX));
        let hex = &a[TOKEN_PREFIX.len()..];
        assert_eq!(hex.len(), 64, "{a}");
        assert!(hex.bytes().all(|c| c.is_ascii_hexdigit()));
    }

    #[test]
    fn bad_files_are_refused_naming_the_entry() {
        let cases = [
            (
                "[[user]]\nname = \"a\"\nrole = \"root\"\ntoken_sha256 = \"00\"\n",
                "unknown variant",
            ),
            (
                "[[user]]\nname = \"a b\"\nrole = \"admin\"\ntoken_sha256 = \"00\"\n",
                "user 1 ('a b'): user name",
            ),
            (
                "[[user]]\nname = \"a\"\nrole = \"admin\"\ntoken_sha256 = \"xyz\"\n",
                "user 1 ('a'): token_sha256 must be 64",
            ),
            (
                "[[user]]\nname = \"a\"\nrole = \"admin\"\n",
                "exactly one credential",
            ),
            (
                "[[user]]\nname = \"a\"\nrole = \"admin\"\ncert_subject = \"CN=a\"\ntoken_sha256 = \"00\"\n",
                "exactly one credential",
            ),
            (
                "[[user]]\nname = \"a\"\nrole = \"admin\"\npassword = \"x\"\n",
                "unknown field",
            ),
            ("this is not toml", "users.toml: not a users file"),
        ];
        for (body, want) in cases {
            let e = file(body).expect_err(body);
            assert!(e.contains(want), "{body:?}: {e}");
            assert!(e.starts_with("users.toml"), "{e}");
        }
        let twice = user("a", "admin", "t1") + &user("a", "observer", "t2");
        assert!(
            file(&twice)
                .expect_err("dup")
                .contains("user 2 ('a'): the name is given twice")
        );
        let same = user("a", "admin", "t1") + &user("b", "observer", "t1");
        assert!(file(&same).expect_err("dup").contains("same token"));
        let subj = "[[user]]\nname = \"a\"\nrole = \"admin\"\ncert_subject = \"CN=x\"\n\
                    [[user]]\nname = \"b\"\nrole = \"admin\"\ncert_subject = \"CN=x\"\n";
        assert!(file(subj).expect_err("dup").contains("cert_subject 'CN=x'"));
        assert!(file("").expect("an empty file is no users").is_empty());
    }

    #[test]
    fn add_and_remove_keep_a_file_that_serve_reads() {
        let dir = std::env::temp_dir().join(format!("tworotor-users-{}", std::process::id()));
        let _ = std::fs::create_dir_all(&dir);
        let p = dir.join("users.toml");
        let _ = std::fs::remove_file(&p);
        let t = add(&p, "alice", Role::Operator, NewCredential::Token)
            .expect("add")
            .expect("a token");
        add(
            &p,
            "lab-pc",
            Role::Observer,
            NewCredential::Subject("CN=lab \"pc\",O=Lab\\, Inc".into()),
        )
        .expect("add subject");
        let e = add(&p, "alice", Role::Admin, NewCredential::Token).expect_err("twice");
        assert!(e.contains("exists already"), "{e}");
        let u = Users::load(&p).expect("loads");
        assert_eq!(u.by_token(&t).map(|u| u.role), Some(Role::Operator));
        assert_eq!(
            u.by_subject("CN=lab \"pc\",O=Lab\\, Inc")
                .map(|u| u.name.as_str()),
            Some("lab-pc")
        );
        let text = std::fs::read_to_string(&p).expect("read");
        assert!(!text.contains(&t), "the token itself is not stored");
        assert!(text.starts_with("# tworotor users"));
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(&p).expect("meta").permissions().mode() & 0o777;
            assert_eq!(mode, 0o600);
        }
        remove(&p, "alice").expect("remove");
        let u = Users::load(&p).expect("loads");
        assert!(u.by_token(&t).is_none());
        assert_eq!(u.len(), 1);
        assert!(
            remove(&p, "alice")
                .expect_err("gone")
                .contains("no user 'alice'")
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_reload_reports_and_publishes_the_change_or_keeps_the_old_users() {
        let dir = std::env::temp_dir().join(format!("tworotor-reload-{}", std::process::id()));
        let _ = std::fs::create_dir_all(&dir);
        let p = dir.join("users.toml");
        std::fs::write(&p, user("a", "admin", "ta") + &user("b", "observer", "tb")).expect("w");
        let d = Directory::file(&p).expect("dir");
        let mut w = d.watch();
        std::fs::write(
            &p,
            user("a", "observer", "ta") + &user("c", "operator", "tc"),
        )
        .expect("w");
        let r = d.reload().expect("reload");
        assert_eq!(r.added, ["c"]);
        assert_eq!(r.removed, ["b"]);
        assert_eq!(r.changed, ["a"]);
        assert!(w.has_changed().expect("open"));
        assert_eq!(w.borrow_and_update().len(), 2);
        std::fs::write(&p, "[[user]]\nname = \"x\"\n").expect("w");
        assert!(d.reload().is_err());
        assert!(d.current().by_token("tc").is_some(), "the old users stay");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
