//! Login throttling: after a few failed logins for one username, or from one address,
//! further attempts are refused for a delay that doubles with each failure (429 with
//! `Retry-After`), before any password is checked. State is in memory, per process.

use std::collections::HashMap;
use std::net::IpAddr;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// When logins start to be held back and for how long.
#[derive(Debug, Clone)]
pub struct LoginThrottleConfig {
    /// Failed logins for one username before the first delay.
    pub free_user_failures: u32,
    /// Failed logins from one address (any usernames) before the first delay.
    pub free_address_failures: u32,
    /// The first delay; each further failure doubles it.
    pub base_delay: Duration,
    /// The longest delay.
    pub max_delay: Duration,
    /// A name or address with no failure for this long starts afresh.
    pub forget_after: Duration,
}

impl Default for LoginThrottleConfig {
    fn default() -> Self {
        Self {
            free_user_failures: 5,
            free_address_failures: 20,
            base_delay: Duration::from_secs(1),
            max_delay: Duration::from_secs(300),
            forget_after: Duration::from_secs(900),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Eq, Hash)]
enum Key {
    User(String),
    /// An IPv4 address, or the /64 network of an IPv6 address.
    Address(IpAddr),
}

#[derive(Debug, Clone, Copy)]
struct Entry {
    failures: u32,
    last_failure: Instant,
    blocked_until: Option<Instant>,
}

/// Entries kept at most; past it, entries without a running delay are dropped first.
const MAX_ENTRIES: usize = 100_000;

#[derive(Debug, Default)]
pub struct LoginThrottle {
    config: LoginThrottleConfig,
    entries: Mutex<HashMap<Key, Entry>>,
}

fn address_key(addr: IpAddr) -> Key {
    match addr {
        IpAddr::V4(_) => Key::Address(addr),
        IpAddr::V6(v6) => match v6.to_ipv4_mapped() {
            Some(v4) => Key::Address(IpAddr::V4(v4)),
            None => {
                let mut seg = v6.segments();
                seg[4..].fill(0);
                Key::Address(IpAddr::V6(seg.into()))
            }
        },
    }
}

impl LoginThrottle {
    pub fn new(config: LoginThrottleConfig) -> Self {
        Self {
            config,
            entries: Mutex::new(HashMap::new()),
        }
    }

    fn keys(username: &str, addr: Option<IpAddr>) -> Vec<Key> {
        let mut keys = vec![Key::User(username.trim().to_string())];
        keys.extend(addr.map(address_key));
        keys
    }

    /// `Err(wait)` while `username` or `addr` is held back.
    pub fn check(&self, username: &str, addr: Option<IpAddr>) -> Result<(), Duration> {
        let now = Instant::now();
        let mut entries = self.entries.lock().unwrap_or_else(|p| p.into_inner());
        let mut wait = Duration::ZERO;
        for key in Self::keys(username, addr) {
            let Some(&e) = entries.get(&key) else {
                continue;
            };
            if now.duration_since(e.last_failure) > self.config.forget_after {
                entries.remove(&key);
                continue;
            }
            if let Some(until) = e.blocked_until {
                wait = wait.max(until.saturating_duration_since(now));
            }
        }
        if wait.is_zero() { Ok(()) } else { Err(wait) }
    }

    /// Count a failed login; returns the delay it started, if any.
    pub fn failed(&self, username: &str, addr: Option<IpAddr>) -> Option<Duration> {
        let now = Instant::now();
        let mut entries = self.entries.lock().unwrap_or_else(|p| p.into_inner());
        if entries.len() >= MAX_ENTRIES {
            let forget = self.config.forget_after;
            entries.retain(|_, e| {
                e.blocked_until.is_some_and(|u| u > now)
                    || now.duration_since(e.last_failure) < forget
            });
            if entries.len() >= MAX_ENTRIES {
                entries.retain(|_, e| e.blocked_until.is_some_and(|u| u > now));
            }
        }
        let mut started = None;
        for key in Self::keys(username, addr) {
            let free = match key {
                Key::User(_) => self.config.free_user_failures,
                Key::Address(_) => self.config.free_address_failures,
            };
            let e = entries.entry(key).or_insert(Entry {
                failures: 0,
                last_failure: now,
                blocked_until: None,
            });
            if now.duration_since(e.last_failure) > self.config.forget_after {
                e.failures = 0;
            }
            e.failures = e.failures.saturating_add(1);
            e.last_failure = now;
            if e.failures > free {
                let doublings = (e.failures - free - 1).min(20);
                let delay = self
                    .config
                    .base_delay
                    .saturating_mul(1 << doublings)
                    .min(self.config.max_delay);
                e.blocked_until = Some(now + delay);
                started = Some(started.map_or(delay, |d: Duration| d.max(delay)));
            }
        }
        started
    }

    /// A successful login clears the username's failures (not the address's: one good
    /// account must not reset an address that is guessing others).
    pub fn succeeded(&self, username: &str) {
        let mut entries = self.entries.lock().unwrap_or_else(|p| p.into_inner());
        entries.remove(&Key::User(username.trim().to_string()));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn delays_start_after_the_free_failures_and_double() {
        let t = LoginThrottle::new(LoginThrottleConfig {
            free_user_failures: 2,
            free_address_failures: 3,
            base_delay: Duration::from_secs(1),
            max_delay: Duration::from_secs(5),
            forget_after: Duration::from_secs(60),
        });
        let ip: IpAddr = "10.0.0.1".parse().unwrap();
        assert_eq!(t.failed("bob", Some(ip)), None);
        assert_eq!(t.failed("bob", Some(ip)), None);
        assert!(t.check("bob", Some(ip)).is_ok());
        assert_eq!(t.failed("bob", Some(ip)), Some(Duration::from_secs(1)));
        assert!(t.check("bob", None).is_err());
        // The fourth failure from the address also delays other names from it.
        assert_eq!(t.failed("bob", Some(ip)), Some(Duration::from_secs(2)));
        assert!(t.check("carol", Some(ip)).is_err());
        assert!(t.check("carol", Some("10.0.0.2".parse().unwrap())).is_ok());
        for _ in 0..10 {
            t.failed("bob", Some(ip));
        }
        let wait = t.check("bob", None).unwrap_err();
        assert!(wait <= Duration::from_secs(5), "{wait:?}");
        t.succeeded("bob");
        assert!(t.check("bob", None).is_ok());
        // IPv6 addresses count per /64.
        assert_eq!(
            address_key("2001:db8::1".parse().unwrap()),
            address_key("2001:db8::ffff:2".parse().unwrap())
        );
    }
}
