//! `tworotor user add|remove|list`: the users file that `serve --users` reads. `add` prints the
//! new token once, alone on stdout (its last line); the file keeps only its SHA-256.

use super::CliError;
use clap::{Args, Subcommand};
use std::path::PathBuf;
use tworotor_server::roles::Role;
use tworotor_server::users::{self, NewCredential, Users};

/// The `user` subcommands.
#[derive(Debug, Subcommand)]
pub enum UserCmd {
    /// Add a user (creating the file): with a new token, printed once on the last line of
    /// stdout, or with --cert-subject for a TLS client certificate.
    Add(AddArgs),
    /// Remove a user (a running server drops it on SIGHUP, or within a second by itself).
    Remove(RemoveArgs),
    /// List the users: name, role, credential.
    List(ListArgs),
}

#[derive(Debug, Args)]
pub struct AddArgs {
    /// The users file.
    #[arg(long)]
    users: PathBuf,
    /// observer (watch, e-stop), operator (fly) or admin (motor tests, calibration, clear e-stop).
    #[arg(long, value_parser = Role::parse)]
    role: Role,
    /// Identify the user by this TLS client certificate subject (RFC 4514, as `openssl x509
    /// -noout -subject -nameopt RFC2253` prints it) instead of a token.
    #[arg(long)]
    cert_subject: Option<String>,
    /// The user's name (1 to 64 of A-Z a-z 0-9 . _ @ -).
    name: String,
}

#[derive(Debug, Args)]
pub struct RemoveArgs {
    /// The users file.
    #[arg(long)]
    users: PathBuf,
    /// The user's name.
    name: String,
}

#[derive(Debug, Args)]
pub struct ListArgs {
    /// The users file.
    #[arg(long)]
    users: PathBuf,
}

/// Runs a `user` subcommand.
pub fn run(c: &UserCmd) -> Result<(), CliError> {
    match c {
        UserCmd::Add(a) => {
            users::check_name(&a.name).map_err(CliError::Usage)?;
            let cred = match &a.cert_subject {
                Some(s) => NewCredential::Subject(s.clone()),
                None => NewCredential::Token,
            };
            let token = users::add(&a.users, &a.name, a.role, cred).map_err(CliError::File)?;
            eprintln!(
                "added user '{}' ({}) to {}{}",
                a.name,
                a.role,
                a.users.display(),
                if token.is_some() {
                    "; its token follows, shown this once (the file keeps only its SHA-256)"
                } else {
                    ""
                }
            );
            if let Some(t) = token {
                println!("{t}");
            }
            Ok(())
        }
        UserCmd::Remove(a) => {
            users::remove(&a.users, &a.name).map_err(CliError::File)?;
            eprintln!("removed user '{}' from {}", a.name, a.users.display());
            Ok(())
        }
        UserCmd::List(a) => {
            let u = Users::load(&a.users).map_err(CliError::File)?;
            for u in u.iter() {
                let cred = match &u.cert_subject {
                    Some(s) => format!("certificate {s}"),
                    None => "token".to_string(),
                };
                println!("{:<24} {:<9} {cred}", u.name, u.role.name());
            }
            Ok(())
        }
    }
}
