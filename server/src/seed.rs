//! First start: an admin account, an optional admin API token, and a demo project with
//! a demo object (a mug-like cup generated here, so the binary needs no data files).

use std::fmt::Write as _;

use capgrasp_store::users::TokenStatus;
use capgrasp_store::{StoreError, projects, users};

use crate::app::AppState;
use crate::auth;

/// What first start created, for `capgrasp serve` to print once.
#[derive(Debug, Clone)]
pub struct SeedReport {
    pub admin_username: String,
    /// Set when the password was generated (not given by `CAPGRASP_ADMIN_PASSWORD`).
    pub generated_password: Option<String>,
    pub demo_project_id: Option<i64>,
}

pub const ADMIN_USERNAME: &str = "admin";
pub const DEMO_PROJECT: &str = "Demo";

/// Seed an empty database; returns None when it already had users. Safe to run at
/// every start, whatever the database holds and the configuration says: the admin
/// token from the configuration is registered when no token has its secret, and a
/// token with that secret that was revoked stays revoked (with a warning).
pub async fn first_start(state: &AppState) -> anyhow::Result<Option<SeedReport>> {
    let report = if users::count_users(&state.db).await? == 0 {
        create_admin_and_demo(state).await?
    } else {
        None
    };
    if let Some(token) = &state.config.admin_token {
        register_admin_token(state, token).await?;
    }
    Ok(report)
}

/// The name the configured admin token is stored under.
pub const ADMIN_TOKEN_NAME: &str = "CAPGRASP_ADMIN_TOKEN";

async fn register_admin_token(state: &AppState, token: &str) -> anyhow::Result<()> {
    match users::token_status(&state.db, token).await? {
        TokenStatus::Active { .. } => {}
        TokenStatus::Revoked { revoked_at, .. } => tracing::warn!(
            %revoked_at,
            "CAPGRASP_ADMIN_TOKEN names a token that was revoked; it stays revoked \
             (unset the variable, or set a new secret to register a new token)"
        ),
        TokenStatus::Unknown => match users::find_user(&state.db, ADMIN_USERNAME).await? {
            Some(admin) => {
                // A second process starting at the same moment may have stored it first.
                users::register_token_once(&state.db, admin.id, ADMIN_TOKEN_NAME, token).await?;
            }
            None => tracing::warn!(
                "CAPGRASP_ADMIN_TOKEN is set but there is no user {ADMIN_USERNAME:?} to give it to; \
                 it is not registered"
            ),
        },
    }
    Ok(())
}

/// None when another process starting at the same moment created the admin first.
async fn create_admin_and_demo(state: &AppState) -> anyhow::Result<Option<SeedReport>> {
    let (password, generated) = match &state.config.admin_password {
        Some(p) => (p.clone(), None),
        None => {
            let p = auth::random_secret()[..20].to_string();
            (p.clone(), Some(p))
        }
    };
    let hash = auth::hash_password_async(password)
        .await
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let admin = match users::create_user(&state.db, ADMIN_USERNAME, Some(&hash), true).await {
        Ok(admin) => admin,
        Err(StoreError::Conflict(_)) => return Ok(None),
        Err(e) => return Err(e.into()),
    };
    let mut demo_project_id = None;
    if state.config.seed_demo {
        let project = projects::create_project(
            &state.db,
            DEMO_PROJECT,
            "A demo project with a generated mug to try sampling on.",
            admin.id,
        )
        .await?;
        let obj = demo_mug_obj();
        let mut writer = state.blobs.writer().await?;
        writer.write(obj.as_bytes()).await?;
        crate::routes::objects::ingest(
            state,
            writer,
            "demo-mug.obj",
            "Demo mug".into(),
            1.0,
            project.id,
            Some(admin.id),
        )
        .await
        .map_err(|e| anyhow::anyhow!("demo object: {e}"))?;
        demo_project_id = Some(project.id);
    }
    Ok(Some(SeedReport {
        admin_username: admin.username,
        generated_password: generated,
        demo_project_id,
    }))
}

/// A closed, outward-oriented cup in metres: 8 cm across, 10 cm tall, 5 mm walls,
/// open at the top (z up), as OBJ text.
pub fn demo_mug_obj() -> String {
    const SEGMENTS: usize = 48;
    let (r_out, r_in, height, floor) = (0.04_f64, 0.035_f64, 0.10_f64, 0.006_f64);
    // Rings: outer bottom, outer top, inner top, inner floor; then two centre points.
    let rings = [(r_out, 0.0), (r_out, height), (r_in, height), (r_in, floor)];
    let mut out = String::from("# capgrasp demo mug\no demo_mug\n");
    for (r, z) in rings {
        for i in 0..SEGMENTS {
            let a = std::f64::consts::TAU * i as f64 / SEGMENTS as f64;
            let _ = writeln!(out, "v {:.6} {:.6} {:.6}", r * a.cos(), r * a.sin(), z);
        }
    }
    let bottom_centre = 4 * SEGMENTS + 1;
    let floor_centre = 4 * SEGMENTS + 2;
    let _ = writeln!(out, "v 0 0 0\nv 0 0 {floor:.6}");
    // OBJ indices are 1-based; ring k, segment i.
    let v = |k: usize, i: usize| k * SEGMENTS + (i % SEGMENTS) + 1;
    for i in 0..SEGMENTS {
        let j = i + 1;
        // Wall strips between consecutive rings (outer wall, rim, inner wall).
        for k in 0..3 {
            let _ = writeln!(out, "f {} {} {}", v(k, i), v(k, j), v(k + 1, j));
            let _ = writeln!(out, "f {} {} {}", v(k, i), v(k + 1, j), v(k + 1, i));
        }
        // Outside bottom faces down, inside floor faces up.
        let _ = writeln!(out, "f {} {} {}", bottom_centre, v(0, j), v(0, i));
        let _ = writeln!(out, "f {} {} {}", floor_centre, v(3, i), v(3, j));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn demo_mug_is_a_readable_mesh_of_mug_size() {
        let scan = capgrasp_scan::read_bytes(
            demo_mug_obj().as_bytes(),
            Some("demo-mug.obj"),
            &capgrasp_scan::ReadOptions::default(),
        )
        .unwrap();
        assert!(scan.is_mesh());
        assert_eq!(scan.triangles.len(), 48 * 8);
        let (lo, hi) = scan.bbox();
        assert!((hi.z - lo.z - 0.10).abs() < 1e-6);
        assert!((hi.x - lo.x - 0.08).abs() < 1e-3);
    }
}
