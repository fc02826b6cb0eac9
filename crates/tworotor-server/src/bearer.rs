//! The `authorization` value of a call: RFC 7235 credentials with RFC 6750's Bearer scheme, and
//! the refusal, in words that never echo what might be a secret, of anything else.

use super::error::ServerError;

/// What an `authorization` value carries, read as RFC 7235 writes credentials
/// (`auth-scheme 1*SP token68`, the scheme case-insensitive) with RFC 6750's `Bearer` scheme.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Credentials<'a> {
    /// The Bearer scheme (in any letter case) and its token, possibly empty.
    Bearer(&'a str),
    /// Another scheme. Named only when it is one of [`KNOWN_SCHEMES`]: any other word might be
    /// a secret sent in the wrong place, and error messages travel to clients and logs.
    OtherScheme(Option<&'static str>),
    /// One word and no credentials (a bare token, say).
    NoScheme,
}

/// HTTP authentication schemes of the IANA registry that a client may send by mistake.
const KNOWN_SCHEMES: &[&str] = &[
    "Basic",
    "Digest",
    "Negotiate",
    "NTLM",
    "HOBA",
    "Mutual",
    "OAuth",
    "DPoP",
    "PrivateToken",
    "SCRAM-SHA-1",
    "SCRAM-SHA-256",
    "vapid",
    "AWS4-HMAC-SHA256",
];

/// Splits an `authorization` value into its scheme and credentials.
fn parse_authorization(value: &str) -> Credentials<'_> {
    let value = value.trim_matches([' ', '\t']);
    let (scheme, rest) = match value.split_once(' ') {
        Some((s, r)) => (s, r.trim_start_matches(' ')),
        None if value.eq_ignore_ascii_case("bearer") => return Credentials::Bearer(""),
        None => return Credentials::NoScheme,
    };
    if scheme.eq_ignore_ascii_case("bearer") {
        Credentials::Bearer(rest)
    } else {
        Credentials::OtherScheme(
            KNOWN_SCHEMES
                .iter()
                .find(|k| k.eq_ignore_ascii_case(scheme))
                .copied(),
        )
    }
}

pub const HOW: &str = "send 'authorization: Bearer <token>'";

/// The bearer token in an `authorization` value, or the refusal naming what is wrong with it.
pub fn token(value: &http::HeaderValue) -> Result<&str, ServerError> {
    let refuse = |m: String| Err(ServerError::Unauthenticated(m));
    if value.is_empty() {
        return refuse(format!("missing authorization metadata: {HOW}"));
    }
    let Ok(v) = value.to_str() else {
        return refuse(format!(
            "the authorization metadata is not printable ASCII: {HOW}"
        ));
    };
    match parse_authorization(v) {
        Credentials::Bearer(t) => Ok(t),
        Credentials::OtherScheme(Some(s)) => refuse(format!(
            "the authorization scheme '{s}' is not accepted here: {HOW}"
        )),
        Credentials::OtherScheme(None) => {
            refuse(format!("the authorization scheme is not Bearer: {HOW}"))
        }
        Credentials::NoScheme => refuse(format!("the authorization metadata has no scheme: {HOW}")),
    }
}

#[cfg(test)]
mod tests {
    use super::{Credentials, parse_authorization};

    #[track_caller]
    fn check(value: &str, want: Credentials<'_>) {
        assert_eq!(parse_authorization(value), want, "{value:?}");
    }

    #[test]
    fn the_scheme_is_case_insensitive_and_its_token_follows_one_or_more_spaces() {
        check("Bearer abc", Credentials::Bearer("abc"));
        check("bearer abc", Credentials::Bearer("abc"));
        check("BEARER abc", Credentials::Bearer("abc"));
        check("bEaReR   abc ", Credentials::Bearer("abc"));
        check(" Bearer abc", Credentials::Bearer("abc"));
        check("Bearer", Credentials::Bearer(""));
        check("Bearer ", Credentials::Bearer(""));
        // The token itself is case-sensitive and kept whole.
        check("Bearer aBc.D-e_f~+/=", Credentials::Bearer("aBc.D-e_f~+/="));
    }

    #[test]
    fn another_scheme_is_named_only_when_it_is_a_registered_one() {
        check(
            "Basic dXNlcjpwdw==",
            Credentials::OtherScheme(Some("Basic")),
        );
        check(
            "basic dXNlcjpwdw==",
            Credentials::OtherScheme(Some("Basic")),
        );
        check("Digest x=1", Credentials::OtherScheme(Some("Digest")));
        check("s3cret more", Credentials::OtherScheme(None));
        check("Bearer: abc", Credentials::OtherScheme(None));
        check("s3cret", Credentials::NoScheme);
        check("", Credentials::NoScheme);
    }
}
