//! API keys. When keys are configured, every `/v1` call needs `Authorization: Bearer <key>`,
//! and a job belongs to the key that created it: another key's job answers 404, as if it did
//! not exist. Keys are kept only as SHA-256 digests; a job's owner is the key's fingerprint,
//! stable across restarts, so a key finds its jobs again after one.
//!
//! The check is the [`Owner`] extractor, which every `/v1` handler takes.

use super::error::ApiError;
use super::queue::hex;
use super::state::AppState;
use axum::extract::FromRequestParts;
use axum::http::header;
use axum::http::request::Parts;
use sha2::{Digest, Sha256};
use std::collections::HashMap;

/// The configured keys, by digest.
#[derive(Debug, Default)]
pub struct ApiKeys {
    owners: HashMap<[u8; 32], String>,
}

fn digest(key: &str) -> [u8; 32] {
    Sha256::digest(key.as_bytes()).into()
}

/// The fingerprint a key's jobs are stored under.
pub fn fingerprint(key: &str) -> String {
    let d = Sha256::digest(format!("tubehex-owner:{key}").as_bytes());
    hex(&d[..16])
}

impl ApiKeys {
    /// These keys; none means authentication is off.
    pub fn new(keys: &[String]) -> ApiKeys {
        ApiKeys {
            owners: keys.iter().map(|k| (digest(k), fingerprint(k))).collect(),
        }
    }

    /// Whether calls need a key.
    pub fn enabled(&self) -> bool {
        !self.owners.is_empty()
    }

    /// The owner fingerprint of a presented key, if it is one of ours. Comparing fixed-size
    /// digests in a hash map leaks nothing useful about the keys through timing.
    pub fn owner_of(&self, key: &str) -> Option<&str> {
        self.owners.get(&digest(key)).map(String::as_str)
    }
}

/// Who is calling: the fingerprint of their API key, or empty when keys are off.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Owner(pub String);

impl FromRequestParts<AppState> for Owner {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, ApiError> {
        if !state.keys.enabled() {
            return Ok(Owner(String::new()));
        }
        let value = parts
            .headers
            .get(header::AUTHORIZATION)
            .ok_or_else(|| {
                ApiError::Unauthorized(
                    "this service needs an API key: send Authorization: Bearer <key>".into(),
                )
            })?
            .to_str()
            .map_err(|_| ApiError::Unauthorized("the Authorization header is not text".into()))?;
        let token = value
            .strip_prefix("Bearer ")
            .or_else(|| value.strip_prefix("bearer "))
            .ok_or_else(|| ApiError::Unauthorized("use Authorization: Bearer <key>".into()))?
            .trim();
        state
            .keys
            .owner_of(token)
            .map(|o| Owner(o.to_string()))
            .ok_or_else(|| ApiError::Unauthorized("unknown API key".into()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_map_to_stable_distinct_owners() {
        let keys = ApiKeys::new(&["alpha".into(), "beta".into()]);
        assert!(keys.enabled());
        assert_eq!(keys.owner_of("alpha"), Some(fingerprint("alpha").as_str()));
        assert_ne!(keys.owner_of("alpha"), keys.owner_of("beta"));
        assert_eq!(keys.owner_of("gamma"), None);
        assert!(!ApiKeys::new(&[]).enabled());
    }
}
