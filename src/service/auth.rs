//! Who a request comes from (issue 20): API tokens (`--token`, `--tokens-file`), signed
//! expiring links for the clients that cannot send a header (a browser's download or
//! WebSocket, Foxglove opening a file by URL), and the client's address behind a trusted
//! proxy (`--trusted-proxy`).
//!
//! A run's quota key ([`Caller::quota_key`]) is the token's name on a server with tokens,
//! the client's address on one without: behind a proxy every client would otherwise share
//! the proxy's address and its quota.

use base64::Engine;
use base64::engine::general_purpose::URL_SAFE_NO_PAD;
use hmac::{Hmac, KeyInit, Mac};
use sha2::Sha256;
use std::net::IpAddr;
use std::path::Path;

/// One API token: its name (the quota key, the signer of its links, what the log says) and
/// its secret.
#[derive(Clone)]
pub struct ApiToken {
    pub name: String,
    pub secret: String,
}

impl std::fmt::Debug for ApiToken {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ApiToken")
            .field("name", &self.name)
            .finish_non_exhaustive()
    }
}

/// The name `--token` gets among the tokens.
pub const DEFAULT_TOKEN_NAME: &str = "default";

/// Whether `name` may name a token: 1 to 64 of `A-Z a-z 0-9 . _ -` (it goes into links and
/// log lines as it is).
fn valid_name(name: &str) -> bool {
    (1..=64).contains(&name.len())
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'.' | b'_' | b'-'))
}

/// Reads a tokens file: one `NAME SECRET` per line (blank lines and `#` comments skipped).
/// Errors name the file and line; no error shows a secret.
pub fn read_tokens_file(path: &Path) -> Result<Vec<ApiToken>, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read the tokens file {}: {e}", path.display()))?;
    parse_tokens(&text).map_err(|e| format!("{}: {e}", path.display()))
}

/// The tokens of a tokens file's text (see [`read_tokens_file`]).
pub fn parse_tokens(text: &str) -> Result<Vec<ApiToken>, String> {
    let mut tokens: Vec<ApiToken> = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let n = i + 1;
        let mut words = line.split_whitespace();
        let (Some(name), Some(secret), None) = (words.next(), words.next(), words.next()) else {
            return Err(format!(
                "line {n}: expected `NAME SECRET` (two words), found {} words",
                line.split_whitespace().count()
            ));
        };
        if !valid_name(name) {
            return Err(format!(
                "line {n}: the name {name:?} is not 1 to 64 of A-Z a-z 0-9 . _ -"
            ));
        }
        add_token(&mut tokens, name, secret).map_err(|e| format!("line {n}: {e}"))?;
    }
    if tokens.is_empty() {
        return Err("no tokens in it (one `NAME SECRET` per line)".into());
    }
    Ok(tokens)
}

/// Adds a token, refusing a name or secret already there (a secret shared by two names
/// would make the quota key depend on which comes first).
pub fn add_token(tokens: &mut Vec<ApiToken>, name: &str, secret: &str) -> Result<(), String> {
    if secret.is_empty() {
        return Err(format!("token {name:?} has an empty secret"));
    }
    if tokens.iter().any(|t| t.name == name) {
        return Err(format!("the token name {name:?} is used twice"));
    }
    if tokens.iter().any(|t| t.secret == secret) {
        return Err(format!(
            "token {name:?} has the same secret as token {:?}",
            tokens
                .iter()
                .find(|t| t.secret == secret)
                .map_or("", |t| &t.name)
        ));
    }
    tokens.push(ApiToken {
        name: name.to_string(),
        secret: secret.to_string(),
    });
    Ok(())
}

/// The token whose secret is `given`, compared in constant time against every token.
pub fn token_for<'a>(tokens: &'a [ApiToken], given: &[u8]) -> Option<&'a ApiToken> {
    // Every token is compared, so the time does not say which one (or how far) matched.
    tokens.iter().fold(None, |found, t| {
        match constant_time_eq(given, t.secret.as_bytes()) {
            true => Some(t),
            false => found,
        }
    })
}

fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// Who made a request, as the authenticate middleware found it (a request extension).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Caller {
    /// With a token, named.
    Token(String),
    /// With a signed link of this token.
    Link(String),
    /// Without a token, from this address (the proxy's client behind a trusted proxy).
    Address(IpAddr),
}

impl Caller {
    /// The key the per-client quota counts runs under.
    pub fn quota_key(&self) -> String {
        match self {
            Caller::Token(name) | Caller::Link(name) => format!("token:{name}"),
            Caller::Address(ip) => ip.to_string(),
        }
    }
}

/// A proxy address range (`10.0.0.0/8`, `::1`, `192.168.1.7`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Cidr {
    addr: IpAddr,
    prefix: u8,
}

impl Cidr {
    pub fn parse(s: &str) -> Result<Cidr, String> {
        let s = s.trim();
        let (addr, prefix) = match s.split_once('/') {
            Some((a, p)) => (a, Some(p)),
            None => (s, None),
        };
        let addr: IpAddr = addr
            .trim_start_matches('[')
            .trim_end_matches(']')
            .parse()
            .map_err(|_| format!("{s:?} is not an IP address or CIDR range (10.0.0.0/8)"))?;
        let max = if addr.is_ipv4() { 32 } else { 128 };
        let prefix = match prefix {
            None => max,
            Some(p) => match p.parse::<u8>() {
                Ok(p) if p <= max => p,
                _ => return Err(format!("{s:?}: the prefix length must be 0 to {max}")),
            },
        };
        Ok(Cidr { addr, prefix })
    }

    pub fn contains(&self, ip: IpAddr) -> bool {
        let ip = canonical(ip);
        let bits = |a: IpAddr| -> u128 {
            match a {
                IpAddr::V4(v) => u128::from(u32::from(v)) << 96,
                IpAddr::V6(v) => u128::from(v),
            }
        };
        if ip.is_ipv4() != self.addr.is_ipv4() {
            return false;
        }
        if self.prefix == 0 {
            return true;
        }
        // IPv4 sits in the top 32 bits, so the prefix counts from the top for both.
        let shift = 128 - u32::from(self.prefix);
        (bits(ip) >> shift) == (bits(self.addr) >> shift)
    }
}

/// An IPv4-mapped IPv6 address as IPv4 (what a dual-stack listener reports).
fn canonical(ip: IpAddr) -> IpAddr {
    match ip {
        IpAddr::V6(v) => v.to_ipv4_mapped().map_or(ip, IpAddr::V4),
        v4 => v4,
    }
}

/// The client's address: the peer's, or, when the peer is a trusted proxy, the last
/// address in `X-Forwarded-For` that is not a trusted proxy (each proxy appends the address
/// it was reached from, so only the entries from the right up to the first untrusted one
/// can be believed). A malformed header leaves the proxy's own address.
pub fn client_address(peer: IpAddr, forwarded_for: &[&str], trusted: &[Cidr]) -> IpAddr {
    let peer = canonical(peer);
    let is_trusted = |ip: IpAddr| trusted.iter().any(|c| c.contains(ip));
    if !is_trusted(peer) {
        return peer;
    }
    let entries: Vec<&str> = forwarded_for
        .iter()
        .flat_map(|h| h.split(','))
        .map(str::trim)
        .filter(|e| !e.is_empty())
        .collect();
    let mut client = peer;
    for entry in entries.iter().rev() {
        let Some(ip) = forwarded_ip(entry) else {
            return client;
        };
        client = ip;
        if !is_trusted(ip) {
            return ip;
        }
    }
    client
}

/// An `X-Forwarded-For` entry's address: `1.2.3.4`, `1.2.3.4:5678`, `::1`, `[::1]:5678`.
fn forwarded_ip(entry: &str) -> Option<IpAddr> {
    if let Ok(ip) = entry.parse::<IpAddr>() {
        return Some(canonical(ip));
    }
    if let Some(rest) = entry.strip_prefix('[') {
        return rest.split(']').next()?.parse().ok().map(canonical);
    }
    let (host, port) = entry.rsplit_once(':')?;
    port.parse::<u16>().ok()?;
    host.parse::<std::net::Ipv4Addr>().ok().map(IpAddr::V4)
}

/// The query parameters of a signed link.
pub const LINK_PARAMS: [&str; 3] = ["expires", "key", "signature"];

/// Longest a link may live: a week.
pub const MAX_LINK_SECONDS: u64 = 7 * 86_400;

/// The MAC of a link granting reads of run `run` until `expires` (Unix seconds), under
/// `token`'s secret.
fn link_mac(token: &ApiToken, run: &str, expires: u64) -> Hmac<Sha256> {
    let mut mac =
        Hmac::<Sha256>::new_from_slice(token.secret.as_bytes()).expect("HMAC takes any key");
    mac.update(format!("sphonic link v1\nrun {run}\nexpires {expires}").as_bytes());
    mac
}

/// The query string (without `?`) of a link that lets its holder read run `run` (its
/// record, file, probe stream and WAVs) until `expires`, Unix seconds.
pub fn link_query(token: &ApiToken, run: &str, expires: u64) -> String {
    let signature = URL_SAFE_NO_PAD.encode(link_mac(token, run, expires).finalize().into_bytes());
    format!("expires={expires}&key={}&signature={signature}", token.name)
}

/// A signed link's parameters, well-formed (not yet checked against a token).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LinkParams {
    pub expires: u64,
    pub key: String,
    pub signature: Vec<u8>,
}

impl LinkParams {
    /// The link's parameters among a query's pairs: `None` when it has none of them; an
    /// error naming the parameter when one is missing, repeated or malformed.
    pub fn from_query(pairs: &[(String, String)]) -> Result<Option<LinkParams>, String> {
        if !pairs.iter().any(|(k, _)| LINK_PARAMS.contains(&k.as_str())) {
            return Ok(None);
        }
        let get = |name: &str| -> Result<&str, String> {
            let mut values = pairs.iter().filter(|(k, _)| k == name);
            match (values.next(), values.next()) {
                (Some((_, v)), None) => Ok(v),
                (None, _) => Err(format!(
                    "query parameter `{name}`: a signed link has `expires`, `key` and \
                     `signature` together"
                )),
                (Some(_), Some(_)) => Err(format!("query parameter `{name}` is given twice")),
            }
        };
        let expires = get("expires")?;
        let expires = expires
            .parse()
            .ok()
            .filter(|_| expires.bytes().all(|b| b.is_ascii_digit()))
            .ok_or_else(|| format!("query parameter `expires`: {expires:?} is not Unix seconds"))?;
        let key = get("key")?;
        if !valid_name(key) {
            return Err(format!(
                "query parameter `key`: {key:?} is not a token name (1 to 64 of A-Z a-z 0-9 . _ -)"
            ));
        }
        let signature = get("signature")?;
        let signature = URL_SAFE_NO_PAD
            .decode(signature)
            .ok()
            .filter(|s| s.len() == 32)
            .ok_or_else(|| {
                "query parameter `signature`: not 43 base64url characters (an HMAC-SHA256)"
                    .to_string()
            })?;
        Ok(Some(LinkParams {
            expires,
            key: key.to_string(),
            signature,
        }))
    }
}

/// Why a signed link was refused.
#[derive(Debug, PartialEq, Eq)]
pub enum LinkError {
    /// It expired at this Unix time.
    Expired(u64),
    /// No token has that name (the token was removed) or the signature does not match.
    Invalid,
    /// It was used for another path than one run's reads.
    WrongPath,
}

impl std::fmt::Display for LinkError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LinkError::Expired(at) => write!(
                f,
                "the signed link expired at {}; POST /v1/runs/{{id}}/links (with the token) \
                 gives a new one",
                super::time::format_unix_ms(*at as i64 * 1000)
            ),
            LinkError::Invalid => f.write_str(
                "the signed link's signature does not match (it was altered, or its token \
                 was removed or changed)",
            ),
            LinkError::WrongPath => f.write_str(
                "a signed link reads one run: GET /v1/runs/{id}, its result.mcap, probes and \
                 wav/{probe}",
            ),
        }
    }
}

/// The run a read of `path` concerns, when it is one a link may grant: `/v1/runs/{id}`
/// and the routes below it.
fn run_of(path: &str) -> Option<&str> {
    let rest = path.strip_prefix("/v1/runs/")?;
    let id = rest.split('/').next()?;
    (!id.is_empty()).then_some(id)
}

/// Checks a signed link for a read of `path` at `now` (Unix seconds); the token that
/// signed it.
pub fn verify_link<'a>(
    tokens: &'a [ApiToken],
    path: &str,
    link: &LinkParams,
    now: u64,
) -> Result<&'a ApiToken, LinkError> {
    let run = run_of(path).ok_or(LinkError::WrongPath)?;
    let token = tokens
        .iter()
        .find(|t| t.name == link.key)
        .ok_or(LinkError::Invalid)?;
    link_mac(token, run, link.expires)
        .verify_slice(&link.signature)
        .map_err(|_| LinkError::Invalid)?;
    // After the signature: an expired link is reported as expired only when it was genuine.
    if now > link.expires {
        return Err(LinkError::Expired(link.expires));
    }
    Ok(token)
}

/// Now, Unix seconds.
pub fn unix_now() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tokens() -> Vec<ApiToken> {
        parse_tokens("# who\nalice s3cret-a\n\nbob   s3cret-b  \n").unwrap()
    }

    /// Reference: the tokens file format in docs/service.md; errors name the line.
    #[test]
    fn tokens_file_lines_and_errors() {
        let t = tokens();
        assert_eq!(
            t.iter().map(|t| t.name.as_str()).collect::<Vec<_>>(),
            ["alice", "bob"]
        );
        assert_eq!(token_for(&t, b"s3cret-b").unwrap().name, "bob");
        assert!(token_for(&t, b"s3cret-").is_none());
        let err = parse_tokens("alice a\nbob\n").unwrap_err();
        assert!(err.starts_with("line 2:"), "{err}");
        let err = parse_tokens("alice a\nbob a\n").unwrap_err();
        assert!(
            err.contains("same secret as token \"alice\"") && !err.contains(" a "),
            "{err}"
        );
        let err = parse_tokens("a/b x\n").unwrap_err();
        assert!(err.contains("line 1") && err.contains("name"), "{err}");
        assert!(parse_tokens("# none\n").is_err());
        assert_eq!(format!("{:?}", t[0]), "ApiToken { name: \"alice\", .. }");
    }

    /// Reference: RFC 4632 ranges and the X-Forwarded-For rule (rightmost untrusted entry).
    #[test]
    fn client_address_behind_trusted_proxies() {
        let ip = |s: &str| s.parse::<IpAddr>().unwrap();
        let trusted = [
            Cidr::parse("10.0.0.0/8").unwrap(),
            Cidr::parse("::1").unwrap(),
        ];
        assert!(trusted[0].contains(ip("10.255.1.2")));
        assert!(!trusted[0].contains(ip("11.0.0.1")));
        assert!(trusted[0].contains(ip("::ffff:10.1.2.3")));
        assert!(trusted[1].contains(ip("::1")) && !trusted[1].contains(ip("::2")));
        assert!(Cidr::parse("0.0.0.0/0").unwrap().contains(ip("8.8.8.8")));
        assert!(Cidr::parse("1.2.3.4/33").is_err() && Cidr::parse("x").is_err());
        let v6 = Cidr::parse("fd00::/8").unwrap();
        assert!(v6.contains(ip("fd12::1")) && !v6.contains(ip("fe00::1")));
        // An untrusted peer: its own address, whatever it claims.
        assert_eq!(
            client_address(ip("8.8.8.8"), &["1.1.1.1"], &trusted),
            ip("8.8.8.8")
        );
        // A trusted proxy: the rightmost entry that is no proxy; a forged left part is ignored.
        assert_eq!(
            client_address(ip("10.0.0.1"), &["6.6.6.6, 1.2.3.4", "10.0.0.9"], &trusted),
            ip("1.2.3.4")
        );
        assert_eq!(
            client_address(ip("10.0.0.1"), &["[2001:db8::5]:443"], &trusted),
            ip("2001:db8::5")
        );
        assert_eq!(
            client_address(ip("10.0.0.1"), &["1.2.3.4:80"], &trusted),
            ip("1.2.3.4")
        );
        // No header, or garbage: the proxy's own address (the last believable one).
        assert_eq!(
            client_address(ip("10.0.0.1"), &[], &trusted),
            ip("10.0.0.1")
        );
        assert_eq!(
            client_address(ip("10.0.0.1"), &["nonsense"], &trusted),
            ip("10.0.0.1")
        );
        // Nothing trusted: the peer, always.
        assert_eq!(
            client_address(ip("10.0.0.1"), &["1.2.3.4"], &[]),
            ip("10.0.0.1")
        );
    }

    /// Reference: HMAC-SHA256 (RFC 2104); a link reads one run, until it expires.
    #[test]
    fn signed_links_grant_one_run_until_they_expire() {
        let t = tokens();
        let run = "0b7c4a52-3c5b-4f43-9d52-2a8c3b0c7e11";
        let q = link_query(&t[1], run, 1_000);
        let pairs: Vec<(String, String)> = serde_urlencoded::from_str(&q).unwrap();
        let link = LinkParams::from_query(&pairs).unwrap().unwrap();
        let path = format!("/v1/runs/{run}/result.mcap");
        assert_eq!(verify_link(&t, &path, &link, 999).unwrap().name, "bob");
        assert_eq!(verify_link(&t, &path, &link, 1_000).unwrap().name, "bob");
        assert!(verify_link(&t, &format!("/v1/runs/{run}"), &link, 0).is_ok());
        assert!(verify_link(&t, &format!("/v1/runs/{run}/wav/p1"), &link, 0).is_ok());
        assert_eq!(
            verify_link(&t, &path, &link, 1_001).unwrap_err(),
            LinkError::Expired(1_000)
        );
        let other = "/v1/runs/1b7c4a52-3c5b-4f43-9d52-2a8c3b0c7e11/result.mcap";
        assert_eq!(
            verify_link(&t, other, &link, 0).unwrap_err(),
            LinkError::Invalid
        );
        assert_eq!(
            verify_link(&t, "/v1/runs", &link, 0).unwrap_err(),
            LinkError::WrongPath
        );
        let later = LinkParams {
            expires: 2_000,
            ..link.clone()
        };
        assert_eq!(
            verify_link(&t, &path, &later, 0).unwrap_err(),
            LinkError::Invalid
        );
        let alice = LinkParams {
            key: "alice".into(),
            ..link.clone()
        };
        assert_eq!(
            verify_link(&t, &path, &alice, 0).unwrap_err(),
            LinkError::Invalid
        );
        // The token removed: its links die with it.
        assert_eq!(
            verify_link(&t[..1], &path, &link, 0).unwrap_err(),
            LinkError::Invalid
        );
        // Malformed parameters are named.
        let bad = |q: &str| {
            let pairs: Vec<(String, String)> = serde_urlencoded::from_str(q).unwrap();
            LinkParams::from_query(&pairs).unwrap_err()
        };
        assert!(bad("expires=1&key=bob").contains("`signature`"));
        assert!(bad("expires=-1&key=bob&signature=x").contains("`expires`"));
        assert!(bad("expires=1&key=b%2Fb&signature=x").contains("`key`"));
        assert!(bad("expires=1&key=bob&signature=abc").contains("`signature`"));
        assert!(bad(&format!("{q}&expires=5")).contains("twice"));
        assert_eq!(
            LinkParams::from_query(&[("every".into(), "2".into())]),
            Ok(None)
        );
    }
}
