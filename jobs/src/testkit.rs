//! A kind with an observable side effect, used by the crash tests (through the
//! `jobs-test-worker` binary) and the benchmark: each successful run inserts one row into
//! `job_effects` in its commit step, so "results stored exactly once" can be counted.

use std::time::{Duration, Instant};

use serde::Deserialize;
use serde_json::{Value, json};
use sqlx::SqlitePool;

use capgrasp_models::task::Task;

use crate::context::JobContext;
use crate::kind::{CommitContext, JobFailure, JobKind};

/// Create the `job_effects` table (not part of the product schema).
pub async fn create_effects_table(pool: &SqlitePool) -> Result<(), sqlx::Error> {
    sqlx::query(
        "CREATE TABLE IF NOT EXISTS job_effects (job_id TEXT NOT NULL, attempt INTEGER NOT NULL, \
         partial INTEGER NOT NULL)",
    )
    .execute(pool)
    .await?;
    Ok(())
}

/// `record-effect {ms}`: sleeps `ms` with checkpoints, then records one effect row.
#[derive(Debug, Clone, Copy, Default)]
pub struct RecordEffect;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecordEffectPayload {
    pub ms: u64,
}

impl JobKind for RecordEffect {
    type Payload = RecordEffectPayload;
    type Output = u32;

    fn name(&self) -> &'static str {
        "record-effect"
    }

    fn validate(
        &self,
        payload: &RecordEffectPayload,
        _project: Option<&str>,
    ) -> Result<(), String> {
        if payload.ms > 600_000 {
            Err("ms must be at most 600000".into())
        } else {
            Ok(())
        }
    }

    fn run(&self, payload: RecordEffectPayload, ctx: &JobContext) -> Result<u32, JobFailure> {
        let total = Duration::from_millis(payload.ms);
        let start = Instant::now();
        while start.elapsed() < total {
            ctx.checkpoint(
                start.elapsed().as_secs_f64() / total.as_secs_f64(),
                "working",
            )?;
            std::thread::sleep(
                Duration::from_millis(10).min(total.saturating_sub(start.elapsed())),
            );
        }
        Ok(ctx.attempt())
    }

    async fn commit(&self, attempt: u32, cx: &mut CommitContext<'_>) -> Result<Value, JobFailure> {
        sqlx::query("INSERT INTO job_effects (job_id, attempt, partial) VALUES (?1, ?2, ?3)")
            .bind(cx.job_id.to_string())
            .bind(attempt)
            .bind(cx.partial)
            .execute(&mut *cx.conn)
            .await?;
        Ok(json!({ "attempt": attempt }))
    }
}
