//! CSV exports walk a keyset listing server-side: every page, up to a cap, so one
//! download holds what the paged HTML view shows across all its pages.

use capgrasp_store::dashboards::{JobPage, JobRun};
use capgrasp_store::page::MAX_LIMIT;
use capgrasp_store::{Page, PageRequest};

use super::PageResult;

/// An export stops after this many pages of [`MAX_LIMIT`] rows (50,000 rows) rather
/// than hold an unbounded table in memory.
const MAX_PAGES: usize = 100;

/// One page of any keyset listing: its rows and the cursor of the next page.
pub trait Listing {
    type Row;
    fn into_parts(self) -> (Vec<Self::Row>, Option<String>);
}

impl<T> Listing for Page<T> {
    type Row = T;
    fn into_parts(self) -> (Vec<T>, Option<String>) {
        (self.items, self.next_cursor)
    }
}

impl Listing for JobPage {
    type Row = JobRun;
    fn into_parts(self) -> (Vec<JobRun>, Option<String>) {
        (self.items, self.next_cursor)
    }
}

/// The page size an export asks every listing for: the store's largest.
pub const ROWS_PER_PAGE: i64 = MAX_LIMIT;

/// The page after `cursor` of a listing with numeric cursors.
pub fn page_after(cursor: Option<&str>) -> PageResult<PageRequest> {
    Ok(PageRequest::new(cursor, Some(ROWS_PER_PAGE))?)
}

/// Feeds every row of a listing to `row`, newest first. `fetch` gets the previous
/// page's cursor (`None` for the first page) and returns that page.
///
/// `fetch` is a plain closure returning a future (not an async closure) so that the
/// handler's future stays `Send` for axum.
pub async fn for_each_row<L, F, Fut>(mut fetch: F, mut row: impl FnMut(L::Row)) -> PageResult<()>
where
    L: Listing,
    F: FnMut(Option<String>) -> Fut,
    Fut: Future<Output = PageResult<L>>,
{
    let mut cursor = None;
    for _ in 0..MAX_PAGES {
        let (rows, next) = fetch(cursor.take()).await?.into_parts();
        rows.into_iter().for_each(&mut row);
        match next {
            Some(c) => cursor = Some(c),
            None => break,
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A listing of ids `n..1` (newest first) served `per_page` at a time, keyed like
    /// the store's: the cursor is the last id of the previous page.
    fn listing(
        n: i64,
        per_page: i64,
    ) -> impl FnMut(Option<String>) -> std::future::Ready<PageResult<Page<i64>>> {
        move |cursor| {
            let request = PageRequest::new(cursor.as_deref(), Some(per_page)).map_err(Into::into);
            std::future::ready(request.map(|r| {
                let rows: Vec<i64> = (1..r.before_id().min(n + 1))
                    .rev()
                    .take(r.fetch() as usize)
                    .collect();
                Page::from_rows(rows, &r, |id| *id)
            }))
        }
    }

    #[tokio::test]
    async fn every_row_of_every_page_arrives_once_in_order() {
        let mut seen = Vec::new();
        for_each_row(listing(1234, 500), |id| seen.push(id))
            .await
            .unwrap();
        assert_eq!(seen, (1..=1234).rev().collect::<Vec<_>>());
    }

    #[tokio::test]
    async fn the_walk_stops_at_the_page_cap() {
        let mut seen = 0usize;
        for_each_row(listing(10_000, 7), |_| seen += 1)
            .await
            .unwrap();
        assert_eq!(seen, MAX_PAGES * 7);
    }
}
