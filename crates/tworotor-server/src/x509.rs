//! The subject of an X.509 certificate (DER) as an RFC 4514 string, the form the users file's
//! `cert_subject` takes (`openssl x509 -noout -subject -nameopt RFC2253` prints the same).
//!
//! A small DER reader of our own rather than a certificate crate: the subject is all we need,
//! and rustls has already verified the certificate before we read it. Every length is checked;
//! anything unexpected is an error, never a panic.

/// One DER element: its tag and contents.
#[derive(Debug, Clone, Copy)]
struct Tlv<'a> {
    tag: u8,
    body: &'a [u8],
}

/// Reads one element off the front of `b`; returns it and the rest.
fn tlv(b: &[u8]) -> Result<(Tlv<'_>, &[u8]), String> {
    let (&tag, rest) = b.split_first().ok_or("truncated element")?;
    if tag & 0x1f == 0x1f {
        return Err("multi-byte tags are not used in a certificate's name".into());
    }
    let (&first, rest) = rest.split_first().ok_or("truncated length")?;
    let (len, rest) = if first < 0x80 {
        (first as usize, rest)
    } else {
        let n = (first & 0x7f) as usize;
        if n == 0 || n > 4 || rest.len() < n {
            return Err("bad length".into());
        }
        let len = rest[..n].iter().fold(0usize, |a, &d| (a << 8) | d as usize);
        (len, &rest[n..])
    };
    if rest.len() < len {
        return Err("element longer than its container".into());
    }
    Ok((
        Tlv {
            tag,
            body: &rest[..len],
        },
        &rest[len..],
    ))
}

/// Every element of a constructed element's contents.
fn children(mut b: &[u8]) -> Result<Vec<Tlv<'_>>, String> {
    let mut out = Vec::new();
    while !b.is_empty() {
        let (t, rest) = tlv(b)?;
        out.push(t);
        b = rest;
    }
    Ok(out)
}

const SEQUENCE: u8 = 0x30;
const SET: u8 = 0x31;
const OID: u8 = 0x06;

fn expect<'a>(t: Tlv<'a>, tag: u8, what: &str) -> Result<Tlv<'a>, String> {
    if t.tag == tag {
        Ok(t)
    } else {
        Err(format!("{what}: tag {:#04x}, expected {tag:#04x}", t.tag))
    }
}

/// An OID in dotted form.
fn oid_text(b: &[u8]) -> Result<String, String> {
    let mut arcs: Vec<u64> = Vec::new();
    let mut v: u64 = 0;
    for (i, &c) in b.iter().enumerate() {
        if v > (u64::MAX >> 7) {
            return Err("OID arc too large".into());
        }
        v = (v << 7) | u64::from(c & 0x7f);
        if c & 0x80 == 0 {
            if arcs.is_empty() {
                let first = (v / 40).min(2);
                arcs.push(first);
                arcs.push(v - 40 * first);
            } else {
                arcs.push(v);
            }
            v = 0;
        } else if i + 1 == b.len() {
            return Err("truncated OID".into());
        }
    }
    if arcs.is_empty() {
        return Err("empty OID".into());
    }
    Ok(arcs
        .iter()
        .map(u64::to_string)
        .collect::<Vec<_>>()
        .join("."))
}

/// The short names RFC 4514 (and openssl) use for the common attribute types.
fn short_name(oid: &str) -> Option<&'static str> {
    Some(match oid {
        "2.5.4.3" => "CN",
        "2.5.4.6" => "C",
        "2.5.4.7" => "L",
        "2.5.4.8" => "ST",
        "2.5.4.9" => "STREET",
        "2.5.4.10" => "O",
        "2.5.4.11" => "OU",
        "0.9.2342.19200300.100.1.25" => "DC",
        "0.9.2342.19200300.100.1.1" => "UID",
        "1.2.840.113549.1.9.1" => "emailAddress",
        _ => return None,
    })
}

/// A string value's text, for the string types a name uses.
fn string_value(t: Tlv<'_>) -> Option<String> {
    match t.tag {
        // UTF8String, PrintableString, IA5String, NumericString, VisibleString
        0x0c | 0x13 | 0x16 | 0x12 | 0x1a => std::str::from_utf8(t.body).ok().map(String::from),
        // TeletexString: read as Latin-1, as openssl does.
        0x14 => Some(t.body.iter().map(|&c| c as char).collect()),
        // BMPString: UTF-16BE.
        0x1e if t.body.len() % 2 == 0 => {
            let units: Vec<u16> = t
                .body
                .chunks_exact(2)
                .map(|c| u16::from_be_bytes([c[0], c[1]]))
                .collect();
            String::from_utf16(&units).ok()
        }
        // UniversalString: UTF-32BE.
        0x1c if t.body.len() % 4 == 0 => t
            .body
            .chunks_exact(4)
            .map(|c| char::from_u32(u32::from_be_bytes([c[0], c[1], c[2], c[3]])))
            .collect(),
        _ => None,
    }
}

/// RFC 4514 section 2.4: backslash before the special characters, a leading '#' or space and
/// a trailing space; NUL as \00.
fn escape(v: &str) -> String {
    let n = v.chars().count();
    let mut out = String::with_capacity(v.len());
    for (i, c) in v.chars().enumerate() {
        match c {
            '"' | '+' | ',' | ';' | '<' | '>' | '\\' => {
                out.push('\\');
                out.push(c);
            }
            '#' | ' ' if i == 0 => {
                out.push('\\');
                out.push(c);
            }
            ' ' if i + 1 == n => out.push_str("\\ "),
            '\0' => out.push_str("\\00"),
            c => out.push(c),
        }
    }
    out
}

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

/// One attribute, `TYPE=value`.
fn attribute(atv: Tlv<'_>) -> Result<String, String> {
    let parts = children(expect(atv, SEQUENCE, "attribute")?.body)?;
    let [ty, value] = parts[..] else {
        return Err("an attribute is a type and a value".into());
    };
    let oid = oid_text(expect(ty, OID, "attribute type")?.body)?;
    Ok(match (short_name(&oid), string_value(value)) {
        (Some(name), Some(v)) => format!("{name}={}", escape(&v)),
        // Unknown types (and non-string values) as the OID and the value's DER in hex.
        _ => {
            let mut der = vec![value.tag];
            let len = value.body.len();
            if len < 0x80 {
                der.push(len as u8);
            } else {
                let bytes: Vec<u8> = len
                    .to_be_bytes()
                    .into_iter()
                    .skip_while(|&b| b == 0)
                    .collect();
                der.push(0x80 | bytes.len() as u8);
                der.extend(bytes);
            }
            der.extend_from_slice(value.body);
            format!("{oid}=#{}", hex(&der))
        }
    })
}

/// The subject of a DER certificate as RFC 4514 writes it: the RDNs last first, joined by ',',
/// the attributes of a multi-valued RDN joined by '+'.
pub fn subject(cert_der: &[u8]) -> Result<String, String> {
    let (cert, _) = tlv(cert_der)?;
    let cert = children(expect(cert, SEQUENCE, "certificate")?.body)?;
    let tbs = expect(
        *cert.first().ok_or("empty certificate")?,
        SEQUENCE,
        "tbsCertificate",
    )?;
    let fields = children(tbs.body)?;
    // [0] version (optional), serialNumber, signature, issuer, validity, subject.
    let skip = usize::from(fields.first().is_some_and(|f| f.tag == 0xa0));
    let name = *fields.get(skip + 4).ok_or("no subject")?;
    let rdns = children(expect(name, SEQUENCE, "subject")?.body)?;
    let mut out = Vec::with_capacity(rdns.len());
    for rdn in rdns.iter().rev() {
        let atvs = children(expect(*rdn, SET, "relative distinguished name")?.body)?;
        let parts = atvs
            .into_iter()
            .map(attribute)
            .collect::<Result<Vec<_>, _>>()?;
        out.push(parts.join("+"));
    }
    Ok(out.join(","))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn oids_and_escapes() {
        assert_eq!(oid_text(&[0x55, 0x04, 0x03]).expect("oid"), "2.5.4.3");
        assert_eq!(
            oid_text(&[0x2a, 0x86, 0x48, 0x86, 0xf7, 0x0d, 0x01, 0x09, 0x01]).expect("oid"),
            "1.2.840.113549.1.9.1"
        );
        assert!(oid_text(&[0x86]).is_err());
        assert_eq!(escape("Lab, Inc"), "Lab\\, Inc");
        assert_eq!(escape("#1 "), "\\#1\\ ");
        assert_eq!(escape("a+b=\"c\""), "a\\+b=\\\"c\\\"");
    }

    #[test]
    fn garbage_is_an_error_not_a_panic() {
        for b in [
            &[][..],
            &[0x30],
            &[0x30, 0x85, 1, 1, 1, 1, 1],
            &[0x30, 0x05, 0x30, 0x03],
            &[0x30, 0x02, 0x30, 0x00],
            &[0x1f, 0x00],
        ] {
            assert!(subject(b).is_err(), "{b:?}");
        }
        // Every truncation of a real-looking prefix fails cleanly too.
        let name = [
            0x30, 0x0e, 0x31, 0x0c, 0x30, 0x0a, 0x06, 0x03, 0x55, 0x04, 0x03, 0x0c, 0x03, b'a',
            b'b', b'c',
        ];
        let mut tbs = vec![0x02, 0x01, 0x01, 0x30, 0x00, 0x30, 0x00, 0x30, 0x00];
        tbs.extend_from_slice(&name);
        let mut cert = vec![0x30, (tbs.len() + 2) as u8, 0x30, tbs.len() as u8];
        cert.extend_from_slice(&tbs);
        assert_eq!(subject(&cert).expect("minimal"), "CN=abc");
        for n in 0..cert.len() {
            assert!(subject(&cert[..n]).is_err(), "prefix {n}");
        }
    }
}
