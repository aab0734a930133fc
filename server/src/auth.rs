//! Who is calling and what they may do: bearer API tokens for scripts, session cookies
//! (with a CSRF token on unsafe requests) for browsers, argon2 password hashes, and the
//! per-project role check every handler runs.

use argon2::Argon2;
use argon2::password_hash::{PasswordHash, PasswordHasher, PasswordVerifier, SaltString};
use axum::body::Body;
use axum::extract::{FromRequestParts, Request};
use axum::http::request::Parts;
use axum::http::{HeaderMap, Method, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use capgrasp_store::users::{self, User};
use capgrasp_store::{Role, Scope, projects};

use crate::app::AppState;
use crate::error::{ApiError, ApiResult};

pub const SESSION_COOKIE: &str = "capgrasp_session";
pub const CSRF_COOKIE: &str = "capgrasp_csrf";
pub const CSRF_HEADER: &str = "x-csrf-token";
/// How long a browser session lasts.
pub const SESSION_DAYS: i64 = 7;

/// The authenticated caller of one request.
#[derive(Debug, Clone)]
pub struct Principal {
    pub user: User,
    /// Set when the caller authenticated with a session cookie: the token unsafe
    /// requests must echo in `X-CSRF-Token` (or a form's `csrf_token` field).
    pub csrf_token: Option<String>,
}

impl Principal {
    pub fn scope(&self) -> Scope {
        Scope {
            user_id: self.user.id,
            all_projects: self.user.is_admin,
        }
    }

    /// The caller's role in `project_id`: None when they are not a member (server
    /// admins are admins everywhere).
    pub async fn role_in(&self, state: &AppState, project_id: i64) -> ApiResult<Option<Role>> {
        if self.user.is_admin {
            return Ok(Some(Role::Admin));
        }
        Ok(projects::role_of(&state.db, project_id, self.user.id).await?)
    }

    /// Require at least `min` in `project_id`. A project the caller cannot see answers
    /// 404 with `what` (so ids of other projects reveal nothing); too low a role is 403.
    pub async fn require(
        &self,
        state: &AppState,
        project_id: i64,
        min: Role,
        what: &str,
    ) -> ApiResult<Role> {
        match self.role_in(state, project_id).await? {
            None => Err(ApiError::not_found(what)),
            Some(role) if role < min => Err(ApiError::forbidden(format!(
                "this needs the {min} role in the project; you are {role}"
            ))),
            Some(role) => Ok(role),
        }
    }

    /// Check a CSRF token sent in a form field (HTML form posts cannot set headers).
    pub fn check_form_csrf(&self, token: &str) -> ApiResult<()> {
        match &self.csrf_token {
            Some(expected) if !constant_time_eq(expected, token) => Err(ApiError::forbidden(
                "the form's CSRF token does not match the session",
            )),
            _ => Ok(()),
        }
    }
}

/// The caller, required: 401 without valid credentials, 403 on a cookie request
/// without its CSRF token.
#[derive(Debug, Clone)]
pub struct Auth(pub Principal);

impl FromRequestParts<AppState> for Auth {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> ApiResult<Self> {
        let principal = match parts.extensions.get::<Principal>() {
            Some(p) => p.clone(),
            None => resolve(state, &parts.headers).await?.ok_or_else(|| {
                ApiError::unauthorized(
                    "send `Authorization: Bearer <token>` (see `capgrasp token create`) or log in",
                )
            })?,
        };
        if is_unsafe(&parts.method)
            && let Some(expected) = &principal.csrf_token
        {
            // The header (scripts) or the form's `csrf_token` field, read by `form_csrf`
            // before the handler (HTML forms cannot set headers). Nothing else counts,
            // whatever the request's content type.
            let sent = parts
                .headers
                .get(CSRF_HEADER)
                .and_then(|v| v.to_str().ok())
                .or_else(|| {
                    parts
                        .extensions
                        .get::<FormCsrfToken>()
                        .map(|t| t.0.as_str())
                });
            match sent {
                Some(sent) if constant_time_eq(expected, sent) => {}
                _ => {
                    return Err(ApiError::forbidden(
                        "a request authenticated by cookie needs the session's CSRF token: \
                         the X-CSRF-Token header, or a form's csrf_token field",
                    ));
                }
            }
        }
        Ok(Auth(principal))
    }
}

/// The `csrf_token` field of a form-encoded request body, read by [`form_csrf`].
#[derive(Debug, Clone)]
pub struct FormCsrfToken(pub String);

/// Largest form body [`form_csrf`] reads ahead of the handler.
pub const MAX_FORM_BYTES: usize = 1024 * 1024;

/// Middleware: for an unsafe request that carries a session cookie, no bearer token and
/// no CSRF header, and a form-encoded body, read the body's `csrf_token` field into a
/// [`FormCsrfToken`] extension for [`Auth`] to check, then hand the body on unchanged.
pub async fn form_csrf(req: Request, next: Next) -> Response {
    let h = req.headers();
    let candidate = is_unsafe(req.method())
        && !h.contains_key(header::AUTHORIZATION)
        && !h.contains_key(CSRF_HEADER)
        && cookie(h, SESSION_COOKIE).is_some()
        && h.get(header::CONTENT_TYPE)
            .and_then(|v| v.to_str().ok())
            .is_some_and(|ct| {
                ct.trim_start()
                    .to_ascii_lowercase()
                    .starts_with("application/x-www-form-urlencoded")
            });
    if !candidate {
        return next.run(req).await;
    }
    let (mut parts, body) = req.into_parts();
    let bytes = match axum::body::to_bytes(body, MAX_FORM_BYTES).await {
        Ok(b) => b,
        Err(_) => return ApiError::too_large(MAX_FORM_BYTES as u64).into_response(),
    };
    if let Some(token) = form_field(&bytes, "csrf_token") {
        parts.extensions.insert(FormCsrfToken(token));
    }
    next.run(Request::from_parts(parts, Body::from(bytes)))
        .await
}

/// The first value of `name` in an `application/x-www-form-urlencoded` body.
pub fn form_field(body: &[u8], name: &str) -> Option<String> {
    body.split(|&b| b == b'&').find_map(|pair| {
        let (k, v) = match pair.iter().position(|&b| b == b'=') {
            Some(at) => (&pair[..at], &pair[at + 1..]),
            None => (pair, &[][..]),
        };
        (percent_decode(k) == name).then(|| percent_decode(v))
    })
}

fn percent_decode(s: &[u8]) -> String {
    let mut out = Vec::with_capacity(s.len());
    let mut i = 0;
    while i < s.len() {
        match s[i] {
            b'+' => out.push(b' '),
            b'%' if i + 2 < s.len() => {
                match std::str::from_utf8(&s[i + 1..i + 3])
                    .ok()
                    .and_then(|h| u8::from_str_radix(h, 16).ok())
                {
                    Some(b) => {
                        out.push(b);
                        i += 2;
                    }
                    None => out.push(b'%'),
                }
            }
            b => out.push(b),
        }
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

fn is_unsafe(m: &Method) -> bool {
    !matches!(*m, Method::GET | Method::HEAD | Method::OPTIONS)
}

/// Compare secrets without an early exit on the first differing byte.
pub fn constant_time_eq(a: &str, b: &str) -> bool {
    a.len() == b.len()
        && a.bytes()
            .zip(b.bytes())
            .fold(0u8, |acc, (x, y)| acc | (x ^ y))
            == 0
}

/// Find the caller from the request's headers: a bearer token first, then the session
/// cookie. `Ok(None)` when neither is present; a token that is sent but unknown is 401.
pub async fn resolve(state: &AppState, headers: &HeaderMap) -> ApiResult<Option<Principal>> {
    if let Some(auth) = headers.get(header::AUTHORIZATION) {
        let value = auth.to_str().unwrap_or_default();
        let token = value
            .strip_prefix("Bearer ")
            .or_else(|| value.strip_prefix("bearer "))
            .map(str::trim)
            .ok_or_else(|| {
                ApiError::unauthorized("the Authorization header must be `Bearer <token>`")
            })?;
        let user = users::user_for_token(&state.db, token)
            .await?
            .ok_or_else(|| ApiError::unauthorized("the API token is unknown or revoked"))?;
        return Ok(Some(Principal {
            user,
            csrf_token: None,
        }));
    }
    if let Some(secret) = cookie(headers, SESSION_COOKIE)
        && let Some(session) = users::find_session(&state.db, &secret).await?
    {
        let user = users::get_user(&state.db, session.user_id).await?;
        return Ok(Some(Principal {
            user,
            csrf_token: Some(session.csrf_token),
        }));
    }
    Ok(None)
}

/// The value of cookie `name` in the request.
pub fn cookie(headers: &HeaderMap, name: &str) -> Option<String> {
    headers
        .get_all(header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .filter_map(|kv| kv.trim().split_once('='))
        .find(|(k, _)| *k == name)
        .map(|(_, v)| v.to_string())
}

/// A random secret: 32 bytes as 64 hex characters.
pub fn random_secret() -> String {
    hex::encode(rand::random::<[u8; 32]>())
}

/// argon2id hash (PHC string) of a password. Slow on purpose: call off the async threads.
pub fn hash_password(password: &str) -> Result<String, ApiError> {
    let salt = SaltString::encode_b64(&rand::random::<[u8; 16]>())
        .map_err(|e| ApiError::internal(format!("salt: {e}")))?;
    Argon2::default()
        .hash_password(password.as_bytes(), &salt)
        .map(|h| h.to_string())
        .map_err(|e| ApiError::internal(format!("password hashing: {e}")))
}

pub fn verify_password(phc: &str, password: &str) -> bool {
    PasswordHash::new(phc)
        .map(|h| {
            Argon2::default()
                .verify_password(password.as_bytes(), &h)
                .is_ok()
        })
        .unwrap_or(false)
}

/// Hash on a blocking thread.
pub async fn hash_password_async(password: String) -> ApiResult<String> {
    tokio::task::spawn_blocking(move || hash_password(&password))
        .await
        .map_err(ApiError::internal)?
}

/// The address a request came from, when the server recorded it.
pub fn client_addr(extensions: &axum::http::Extensions) -> Option<std::net::IpAddr> {
    extensions
        .get::<axum::extract::ConnectInfo<std::net::SocketAddr>>()
        .map(|c| c.0.ip())
}

/// Check a password for `username`, from `addr`; None when the user does not exist or
/// it is wrong. While the username or the address is held back after failed logins
/// (see [`crate::throttle`]) this is 429 with `Retry-After`, without checking anything.
pub async fn check_login(
    state: &AppState,
    username: &str,
    password: &str,
    addr: Option<std::net::IpAddr>,
) -> ApiResult<Option<User>> {
    let throttled = |wait| {
        ApiError::too_many_requests(
            "too many failed logins for this account or from this address; wait and retry",
            wait,
        )
    };
    state
        .login_throttle
        .check(username, addr)
        .map_err(throttled)?;
    let user = verify_login(state, username, password).await?;
    match &user {
        Some(_) => state.login_throttle.succeeded(username),
        None => {
            state.login_throttle.failed(username, addr);
        }
    }
    Ok(user)
}

async fn verify_login(state: &AppState, username: &str, password: &str) -> ApiResult<Option<User>> {
    let creds = users::credentials(&state.db, username).await?;
    let Some(creds) = creds else {
        return Ok(None);
    };
    let Some(phc) = creds.password_hash else {
        return Ok(None);
    };
    let password = password.to_string();
    let ok = tokio::task::spawn_blocking(move || verify_password(&phc, &password))
        .await
        .map_err(ApiError::internal)?;
    if !ok {
        return Ok(None);
    }
    Ok(Some(users::get_user(&state.db, creds.id).await?))
}

/// Create an API token for `user_id`; returns the secret, shown once.
pub async fn issue_token(
    db: &capgrasp_store::Db,
    user_id: i64,
    name: &str,
) -> ApiResult<(String, users::ApiToken)> {
    let secret = format!("cg_{}", random_secret());
    let token = users::create_token(db, user_id, name, &secret).await?;
    Ok((secret, token))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn form_fields_are_percent_decoded() {
        assert_eq!(
            form_field(b"a=1&csrf_token=ab%2Bc+d&x", "csrf_token").as_deref(),
            Some("ab+c d")
        );
        assert_eq!(form_field(b"csrf_token", "csrf_token").as_deref(), Some(""));
        assert_eq!(form_field(b"a=%zz%4", "a").as_deref(), Some("%zz%4"));
        assert_eq!(form_field(b"", "csrf_token"), None);
    }
}
