//! Completion callbacks: when a job with a `callback_url` finishes, its final job document is
//! POSTed there, signed the Standard Webhooks way, and retried with exponential backoff.
//! A failed delivery is logged and counted, never reflected on the job.
//!
//! Headers: `webhook-id` (the job id), `webhook-timestamp` (Unix seconds) and, with a
//! configured secret, `webhook-signature: v1,<base64 HMAC-SHA256(secret, "{id}.{timestamp}.{body}")>`.

use super::config::CallbackConfig;
use super::job::{JobDocument, JobRecord};
use base64::Engine;
use hmac::{Hmac, Mac};
use sha2::Sha256;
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

impl Callbacks {
    /// A deliverer with its own HTTP client (no redirects followed).
    pub fn new(config: CallbackConfig) -> Result<Callbacks, reqwest::Error> {
        let client = reqwest::Client::builder()
            .timeout(config.timeout)
            .redirect(reqwest::redirect::Policy::none())
            .user_agent(concat!("tubehex/", env!("CARGO_PKG_VERSION")))
            .build()?;
        Ok(Callbacks {
            client,
            config: Arc::new(config),
        })
    }

    /// Sends the document of `job` to `url` in the background.
    pub fn deliver(&self, rt: &Handle, url: String, job: &JobRecord) {
        let body = match serde_json::to_vec(&JobDocument::of(job)) {
            Ok(b) => b,
            Err(e) => {
                tracing::error!(job = %job.id, error = %e, "cannot serialize callback");
                return;
            }
        };
        let id = job.id.to_string();
        let this = self.clone();
        rt.spawn(async move { this.send_with_retries(url, id, body).await });
    }

    async fn send_with_retries(&self, url: String, id: String, body: Vec<u8>) {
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
