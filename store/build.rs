// Rebuild when a migration is added or edited, so `sqlx::migrate!` embeds the new set.
fn main() {
    println!("cargo:rerun-if-changed=../migrations");
}
