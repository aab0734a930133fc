//! `noop` and `sleep`: kinds with no domain work, for health checks, tests and the
//! queue-overhead benchmark. They go through the same claim / run / commit path as the
//! real kinds.

use std::time::{Duration, Instant};

use serde::Deserialize;
use serde_json::{Value, json};

use capgrasp_models::task::Task;

use crate::context::JobContext;
use crate::kind::{CommitContext, JobFailure, JobKind};

/// Does nothing and succeeds.
#[derive(Debug, Clone, Copy, Default)]
pub struct Noop;

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoopPayload {
    /// Echoed back as the result.
    #[serde(default)]
    pub tag: Option<Value>,
}

impl JobKind for Noop {
    type Payload = NoopPayload;
    type Output = Option<Value>;

    fn name(&self) -> &'static str {
        "noop"
    }

    fn run(&self, payload: NoopPayload, ctx: &JobContext) -> Result<Self::Output, JobFailure> {
        ctx.checkpoint(1.0, "done")?;
        Ok(payload.tag)
    }

    async fn commit(
        &self,
        output: Self::Output,
        _cx: &mut CommitContext<'_>,
    ) -> Result<Value, JobFailure> {
        Ok(json!({ "tag": output }))
    }
}

/// Sleeps in small steps, reporting progress and honouring cancellation; can simulate
/// transient failures.
#[derive(Debug, Clone, Copy, Default)]
pub struct Sleep;

/// The longest sleep accepted (one hour).
pub const MAX_SLEEP_MS: u64 = 3_600_000;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SleepPayload {
    /// Milliseconds of "work".
    pub ms: u64,
    /// Fail with a retryable error on attempts 1..=fail_attempts.
    #[serde(default)]
    pub fail_attempts: u32,
}

const STEP: Duration = Duration::from_millis(20);

impl JobKind for Sleep {
    type Payload = SleepPayload;
    type Output = u64;

    fn name(&self) -> &'static str {
        "sleep"
    }

    fn validate(&self, payload: &SleepPayload, _project: Option<&str>) -> Result<(), String> {
        if payload.ms > MAX_SLEEP_MS {
            return Err(format!(
                "ms must be at most {MAX_SLEEP_MS}, got {}",
                payload.ms
            ));
        }
        Ok(())
    }

    fn run(&self, payload: SleepPayload, ctx: &JobContext) -> Result<u64, JobFailure> {
        let total = Duration::from_millis(payload.ms);
        let start = Instant::now();
        loop {
            let elapsed = start.elapsed();
            let fraction = if total.is_zero() {
                1.0
            } else {
                (elapsed.as_secs_f64() / total.as_secs_f64()).min(1.0)
            };
            ctx.checkpoint(fraction, "sleeping")?;
            if elapsed >= total {
                break;
            }
            std::thread::sleep(STEP.min(total - elapsed));
        }
        if ctx.attempt() <= payload.fail_attempts {
            return Err(JobFailure::retryable(format!(
                "simulated failure on attempt {} of the first {}",
                ctx.attempt(),
                payload.fail_attempts
            )));
        }
        Ok(start.elapsed().as_millis() as u64)
    }

    async fn commit(
        &self,
        slept_ms: u64,
        _cx: &mut CommitContext<'_>,
    ) -> Result<Value, JobFailure> {
        Ok(json!({ "slept_ms": slept_ms }))
    }
}
