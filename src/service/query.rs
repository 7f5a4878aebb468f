//! What the routes share in reading a request: query parameters (unknown names refused by
//! name, integers range-checked) and the run a path names.

use super::Shared;
use super::error::ApiError;
use super::store::RunRow;

/// Query parameters as pairs; unknown names are refused by name.
pub fn query_pairs(raw: Option<&str>, allowed: &[&str]) -> Result<Vec<(String, String)>, ApiError> {
    let pairs: Vec<(String, String)> = serde_urlencoded::from_str(raw.unwrap_or(""))
        .map_err(|e| ApiError::bad_request("bad-query", format!("malformed query string: {e}")))?;
    if let Some((k, _)) = pairs.iter().find(|(k, _)| !allowed.contains(&k.as_str())) {
        return Err(ApiError::bad_request(
            "bad-query",
            format!(
                "unknown query parameter `{k}`; this route takes: {}",
                if allowed.is_empty() {
                    "none".to_string()
                } else {
                    allowed.join(", ")
                }
            ),
        ));
    }
    Ok(pairs)
}

pub fn param<'a>(pairs: &'a [(String, String)], name: &str) -> Option<&'a str> {
    pairs
        .iter()
        .rev()
        .find(|(k, _)| k == name)
        .map(|(_, v)| v.as_str())
}

/// A query integer within `lo..=hi`, named in the error.
pub fn int_param(
    pairs: &[(String, String)],
    name: &str,
    lo: u64,
    hi: u64,
) -> Result<Option<u64>, ApiError> {
    let Some(v) = param(pairs, name) else {
        return Ok(None);
    };
    match v.parse::<u64>() {
        Ok(n) if (lo..=hi).contains(&n) => Ok(Some(n)),
        _ => Err(ApiError::bad_request(
            "bad-query",
            format!("query parameter `{name}` must be an integer in {lo}..={hi}, got `{v}`"),
        )),
    }
}

/// A run id from the path: a UUID, or 400.
pub fn run_id(raw: &str) -> Result<String, ApiError> {
    uuid::Uuid::parse_str(raw)
        .map(|u| u.to_string())
        .map_err(|_| {
            ApiError::bad_request(
                "invalid-id",
                format!("`{raw}` is not a run id (run ids are UUIDs)"),
            )
        })
}

/// The run with this id, or 400/404.
pub fn find_run(shared: &Shared, raw: &str) -> Result<RunRow, ApiError> {
    let id = run_id(raw)?;
    shared
        .store
        .get(&id)?
        .ok_or_else(|| ApiError::not_found(format!("no run with id {id}")))
}
