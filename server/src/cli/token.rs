//! `capgrasp token create --user NAME`: an API token for scripts, printed once.

use std::path::PathBuf;

use super::{CliError, Report};

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    pub action: Action,
}

#[derive(clap::Subcommand, Debug)]
pub enum Action {
    /// Create a token for a user (the user is created, token-only, if missing).
    Create(CreateArgs),
}

#[derive(clap::Args, Debug)]
pub struct CreateArgs {
    /// The user the token acts as.
    #[arg(long)]
    pub user: String,
    /// What the token is for.
    #[arg(long, default_value = "cli")]
    pub name: String,
    /// Folder holding the database.
    #[arg(long, default_value = "./data", env = "CAPGRASP_DATA_DIR")]
    pub data_dir: PathBuf,
    /// Database URL (default: sqlite://<data-dir>/capgrasp.db).
    #[arg(long = "database", env = "CAPGRASP_DATABASE_URL")]
    pub database: Option<String>,
}

pub fn run(args: Args) -> Result<Report, CliError> {
    let Action::Create(args) = args.action;
    capgrasp_store::users::validate_username(&args.user).map_err(CliError::bad_input)?;
    let url = args
        .database
        .unwrap_or_else(|| format!("sqlite://{}", args.data_dir.join("capgrasp.db").display()));
    if !args.data_dir.as_os_str().is_empty() {
        std::fs::create_dir_all(&args.data_dir).map_err(|e| CliError::Failed(e.into()))?;
    }
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| CliError::Failed(e.into()))?;
    runtime.block_on(async move {
        let db = capgrasp_store::connect(&url)
            .await
            .map_err(|e| CliError::Failed(anyhow::anyhow!("cannot open {url}: {e}")))?;
        let (user, created) = match capgrasp_store::users::find_user(&db, &args.user)
            .await
            .map_err(|e| CliError::Failed(e.into()))?
        {
            Some(u) => (u, false),
            None => (
                capgrasp_store::users::create_user(&db, &args.user, None, false)
                    .await
                    .map_err(|e| CliError::Failed(e.into()))?,
                true,
            ),
        };
        let (secret, token) = crate::auth::issue_token(&db, user.id, &args.name)
            .await
            .map_err(|e| CliError::Failed(anyhow::anyhow!("{e}")))?;
        db.close().await;
        let human = format!(
            "{}token for '{}' (id {}): {secret}\nUse it as: Authorization: Bearer {secret}",
            if created { "created user and " } else { "" },
            user.username,
            token.id
        );
        Ok(Report {
            human,
            json: serde_json::json!({
                "user": user.username,
                "user_created": created,
                "token_id": token.id,
                "token": secret,
            }),
        })
    })
}
