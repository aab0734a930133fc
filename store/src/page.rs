//! Cursor pagination: newest first, the cursor is the last id of the previous page.

use serde::{Deserialize, Serialize};

pub const DEFAULT_LIMIT: i64 = 50;
pub const MAX_LIMIT: i64 = 500;

/// What a listing asks for.
#[derive(Debug, Clone, Copy, Default)]
pub struct PageRequest {
    /// Only rows with an id below this one (the previous page's `next_cursor`).
    pub before: Option<i64>,
    pub limit: i64,
}

impl PageRequest {
    pub fn new(cursor: Option<&str>, limit: Option<i64>) -> Result<Self, crate::StoreError> {
        let before = match cursor {
            None | Some("") => None,
            Some(c) => Some(c.parse::<i64>().ok().filter(|v| *v > 0).ok_or_else(|| {
                crate::StoreError::Invalid(format!("cursor {c:?} is not one this server issued"))
            })?),
        };
        let limit = limit.unwrap_or(DEFAULT_LIMIT);
        if !(1..=MAX_LIMIT).contains(&limit) {
            return Err(crate::StoreError::Invalid(format!(
                "limit must be between 1 and {MAX_LIMIT}, got {limit}"
            )));
        }
        Ok(Self { before, limit })
    }

    /// The id bound for `WHERE id < ?` (i64::MAX when starting from the newest).
    pub fn before_id(&self) -> i64 {
        self.before.unwrap_or(i64::MAX)
    }

    /// Rows to fetch: one more than the page, to know whether another page follows.
    pub fn fetch(&self) -> i64 {
        self.limit + 1
    }
}

/// One page of a listing.
#[derive(Debug, Clone, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Page<T> {
    pub items: Vec<T>,
    /// Pass as `cursor` to get the next page; absent on the last page.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub next_cursor: Option<String>,
}

impl<T> Page<T> {
    /// Cut the `limit + 1` fetched rows to a page and derive the next cursor from the
    /// last row kept.
    pub fn from_rows(mut rows: Vec<T>, request: &PageRequest, id_of: impl Fn(&T) -> i64) -> Self {
        let more = rows.len() as i64 > request.limit;
        rows.truncate(request.limit as usize);
        let next_cursor = if more {
            rows.last().map(|r| id_of(r).to_string())
        } else {
            None
        };
        Self {
            items: rows,
            next_cursor,
        }
    }
}
