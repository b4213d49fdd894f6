//! Completion callbacks: when a job with a `callback_url` finishes, its final job document is
//! POSTed there, signed the Standard Webhooks way, and retried with exponential backoff.
//! A failed delivery is logged and counted, never reflected on the job.
//!
//! Headers: `webhook-id` (the job id), `webhook-timestamp` (Unix seconds) and, with a
//! configured secret, `webhook-signature: v1,<base64 HMAC-SHA256(secret, "{id}.{timestamp}.{body}")>`.

use super::config::CallbackConfig;
use super::job::{JobDocument, JobRecord};
use super::store::JobStore;
use base64::Engine;
use hmac::{Hmac, Mac};
use sha2::Sha256;
use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::sync::Arc;
use tokio::runtime::Handle;

/// Delivers callbacks.
#[derive(Clone)]
pub struct Callbacks {
    client: reqwest::Client,
    config: Arc<CallbackConfig>,
}

/// The `webhook-signature` value for a delivery.
pub fn signature(secret: &[u8], id: &str, timestamp: i64, body: &[u8]) -> String {
    // HMAC accepts keys of any length, so this cannot fail.
    let mut mac = match <Hmac<Sha256> as Mac>::new_from_slice(secret) {
        Ok(m) => m,
        Err(_) => return String::new(),
    };
    mac.update(id.as_bytes());
    mac.update(b".");
    mac.update(timestamp.to_string().as_bytes());
    mac.update(b".");
    mac.update(body);
    let sig = mac.finalize().into_bytes();
    format!(
        "v1,{}",
        base64::engine::general_purpose::STANDARD.encode(sig)
    )
}

/// Whether `ip` is an address a callback must not reach unless allowed: loopback,
/// unspecified, private (RFC 1918, unique local), shared (100.64/10), link-local (cloud
/// metadata lives at 169.254.169.254), multicast, broadcast, benchmarking and reserved
/// ranges, and IPv6 forms of these (IPv4-mapped and -compatible).
pub fn is_internal(ip: IpAddr) -> bool {
    match ip {
        IpAddr::V4(v4) => is_internal_v4(v4),
        IpAddr::V6(v6) => {
            if let Some(v4) = v6.to_ipv4() {
                // ::ffff:a.b.c.d and ::a.b.c.d reach the IPv4 address.
                return is_internal_v4(v4) || v6.is_loopback() || v6.is_unspecified();
            }
            let first = v6.segments()[0];
            v6.is_loopback()
                || v6.is_unspecified()
                || v6.is_multicast()
                || (first & 0xfe00) == 0xfc00 // unique local fc00::/7
                || (first & 0xffc0) == 0xfe80 // link-local fe80::/10
                || (first & 0xffc0) == 0xfec0 // site-local fec0::/10 (deprecated)
        }
    }
}

fn is_internal_v4(ip: Ipv4Addr) -> bool {
    let [a, b, ..] = ip.octets();
    ip.is_loopback()
        || ip.is_unspecified()
        || ip.is_private()
        || ip.is_link_local()
        || ip.is_multicast()
        || ip.is_broadcast()
        || a == 0 // "this network"
        || (a == 100 && (64..128).contains(&b)) // shared address space
        || (a == 198 && (b == 18 || b == 19)) // benchmarking
        || a >= 240 // reserved
}

/// Checks a callback URL's host against the internal ranges (literal addresses and
/// `localhost`); names are checked again, resolved, when the callback is sent.
pub fn check_target(url: &reqwest::Url, config: &CallbackConfig) -> Result<(), String> {
    if config.allow_private {
        return Ok(());
    }
    // The URL parser has normalized literal addresses (decimal, hex and short IPv4 forms).
    let internal = match url.host_str() {
        Some(host) => {
            let bare = host.trim_start_matches('[').trim_end_matches(']');
            match bare.parse::<IpAddr>() {
                Ok(ip) => is_internal(ip),
                Err(_) => {
                    let name = bare.trim_end_matches('.').to_ascii_lowercase();
                    name == "localhost" || name.ends_with(".localhost")
                }
            }
        }
        None => true,
    };
    if internal {
        Err(
            "its host is a loopback, private or link-local address, which callbacks may not \
             reach (the service's --allow-private-callbacks allows them)"
                .into(),
        )
    } else {
        Ok(())
    }
}

/// Resolves names for the callback client, keeping only addresses callbacks may reach, so
/// that a public name pointing inside (or rebinding there) is refused too.
struct PublicOnly;

impl reqwest::dns::Resolve for PublicOnly {
    fn resolve(&self, name: reqwest::dns::Name) -> reqwest::dns::Resolving {
        let host = name.as_str().to_string();
        Box::pin(async move {
            let all: Vec<SocketAddr> = tokio::net::lookup_host((host.as_str(), 0)).await?.collect();
            let public: Vec<SocketAddr> =
                all.into_iter().filter(|a| !is_internal(a.ip())).collect();
            if public.is_empty() {
                return Err(format!(
                    "{host} resolves to internal addresses only; callbacks may not reach them"
                )
                .into());
            }
            Ok(Box::new(public.into_iter()) as reqwest::dns::Addrs)
        })
    }
}

impl Callbacks {
    /// A deliverer with its own HTTP client (no redirects followed; internal addresses
    /// refused unless the configuration allows them).
    pub fn new(config: CallbackConfig) -> Result<Callbacks, reqwest::Error> {
        let mut builder = reqwest::Client::builder()
            .timeout(config.timeout)
            .redirect(reqwest::redirect::Policy::none())
            .user_agent(concat!("tubehex/", env!("CARGO_PKG_VERSION")));
        if !config.allow_private {
            builder = builder.dns_resolver(std::sync::Arc::new(PublicOnly));
        }
        let client = builder.build()?;
        Ok(Callbacks {
            client,
            config: Arc::new(config),
        })
    }

    /// Sends the document of `job` to `url` in the background; once delivered (or given up,
    /// or refused) the store marks the callback done, so that only interrupted deliveries
    /// are sent again after a restart.
    pub fn deliver(&self, rt: &Handle, url: String, job: &JobRecord, store: Arc<dyn JobStore>) {
        let body = match serde_json::to_vec(&JobDocument::of(job)) {
            Ok(b) => b,
            Err(e) => {
                tracing::error!(job = %job.id, error = %e, "cannot serialize callback");
                return;
            }
        };
        let (job_id, id) = (job.id, job.id.to_string());
        let this = self.clone();
        rt.spawn(async move {
            this.send_with_retries(url, id, body).await;
            if let Err(e) = store.callback_done(job_id).await {
                tracing::warn!(job = %job_id, error = %e, "cannot mark the callback done");
            }
        });
    }

    async fn send_with_retries(&self, url: String, id: String, body: Vec<u8>) {
        // Literal addresses bypass the resolver: check them here too (a job stored before a
        // restart with another configuration).
        let target = reqwest::Url::parse(&url)
            .map_err(|e| e.to_string())
            .and_then(|u| check_target(&u, &self.config));
        if let Err(why) = target {
            tracing::error!(job = %id, url = %url, %why, "callback refused");
            metrics::counter!("tubehex_callbacks_total", "outcome" => "refused").increment(1);
            return;
        }
        let mut delay = self.config.first_backoff;
        for attempt in 1..=self.config.attempts.max(1) {
            let timestamp = super::job::now_ms() / 1000;
            let mut req = self
                .client
                .post(&url)
                .header("content-type", "application/json")
                .header("webhook-id", &id)
                .header("webhook-timestamp", timestamp.to_string());
            if let Some(secret) = &self.config.secret {
                req = req.header(
                    "webhook-signature",
                    signature(secret.as_bytes(), &id, timestamp, &body),
                );
            }
            match req.body(body.clone()).send().await {
                Ok(resp) if resp.status().is_success() => {
                    tracing::info!(job = %id, attempt, "callback delivered");
                    metrics::counter!("tubehex_callbacks_total", "outcome" => "delivered")
                        .increment(1);
                    return;
                }
                Ok(resp) => {
                    tracing::warn!(job = %id, attempt, status = %resp.status(), "callback refused")
                }
                Err(e) => tracing::warn!(job = %id, attempt, error = %e, "callback failed"),
            }
            if attempt < self.config.attempts {
                tokio::time::sleep(delay).await;
                delay = delay.saturating_mul(2);
            }
        }
        tracing::error!(job = %id, url = %url, "callback given up");
        metrics::counter!("tubehex_callbacks_total", "outcome" => "given_up").increment(1);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn internal_addresses_are_recognized() {
        for ip in [
            "127.0.0.1",
            "10.1.2.3",
            "172.16.0.1",
            "192.168.1.1",
            "169.254.169.254",
            "100.64.0.1",
            "0.0.0.0",
            "224.0.0.1",
            "255.255.255.255",
            "::1",
            "::",
            "fd00::1",
            "fe80::1",
            "::ffff:127.0.0.1",
            "::ffff:10.0.0.1",
        ] {
            assert!(is_internal(ip.parse().unwrap()), "{ip}");
        }
        for ip in ["8.8.8.8", "93.184.216.34", "2606:4700::1111", "172.32.0.1"] {
            assert!(!is_internal(ip.parse().unwrap()), "{ip}");
        }
    }

    #[test]
    fn callback_targets_are_checked_unless_allowed() {
        let mut config = CallbackConfig {
            secret: None,
            attempts: 1,
            first_backoff: std::time::Duration::from_millis(1),
            timeout: std::time::Duration::from_secs(1),
            allow_private: false,
        };
        let url = |s: &str| reqwest::Url::parse(s).unwrap();
        for bad in [
            "http://127.0.0.1:9/x",
            "http://[::1]/x",
            "http://localhost/x",
            "http://api.localhost./x",
            "http://169.254.169.254/latest/meta-data",
            "http://2130706433/x",
        ] {
            assert!(check_target(&url(bad), &config).is_err(), "{bad}");
        }
        assert!(check_target(&url("https://hooks.example.com/x"), &config).is_ok());
        config.allow_private = true;
        assert!(check_target(&url("http://127.0.0.1:9/x"), &config).is_ok());
    }
}
