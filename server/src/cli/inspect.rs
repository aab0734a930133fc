//! `capgrasp inspect FILE`: what a scan file holds.

use capgrasp_scan::{PLAUSIBLE_EXTENT_M, ReadOptions, Scan, Units, read_path};
use serde_json::json;

use super::{CliError, Report};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The scan or mesh file (PLY, PCD, OBJ, STL, XYZ, CSV).
    pub file: std::path::PathBuf,
    /// Metres per file unit.
    #[arg(long, default_value_t = 1.0)]
    pub scale: f64,
    /// Skip points with NaN/infinite coordinates (the missing pixels of organized clouds).
    #[arg(long)]
    pub drop_non_finite: bool,
}

pub fn run(args: Args) -> Result<Report, CliError> {
    let options = ReadOptions {
        scale: args.scale,
        drop_non_finite: args.drop_non_finite,
        ..ReadOptions::default()
    };
    // Every read failure is about the file the user named (missing, unreadable, malformed).
    let scan = read_path(&args.file, &options).map_err(CliError::bad_input)?;
    Ok(report(&args.file, &scan))
}

fn report(file: &std::path::Path, scan: &Scan) -> Report {
    let (lo, hi) = scan.bbox();
    let extent = scan.extent();
    let raw_extent = extent as f64 / scan.scale;
    let warning = scan
        .check_extent(PLAUSIBLE_EXTENT_M.0, PLAUSIBLE_EXTENT_M.1)
        .err()
        .map(|e| e.to_string());
    let suggested = Units::guess_from_extent(raw_extent);
    let yes_no = |b: bool| if b { "yes" } else { "no" };
    let mut human = format!(
        "file:      {}\nformat:    {} ({})\npoints:    {}\nfaces:     {}{}\nbbox min:  [{:.6}, {:.6}, {:.6}] m\nbbox max:  [{:.6}, {:.6}, {:.6}] m\nextent:    {:.6} m (scale {} m per file unit)\nunits:     {} guessed from the file's extent of {:.4} units\nnormals:   {}\ncolours:   {}\n",
        file.display(),
        scan.format,
        scan.encoding.name(),
        scan.points.len(),
        scan.triangles.len(),
        if scan.is_mesh() {
            " (mesh)"
        } else {
            " (point cloud)"
        },
        lo.x,
        lo.y,
        lo.z,
        hi.x,
        hi.y,
        hi.z,
        extent,
        scan.scale,
        scan.units_guess,
        raw_extent,
        yes_no(scan.normals.is_some()),
        yes_no(scan.colors.is_some()),
    );
    if let Some(w) = &warning {
        human.push_str(&format!("warning:   {w}\n"));
    }
    let json = json!({
        "file": file.display().to_string(),
        "format": scan.format,
        "encoding": scan.encoding,
        "points": scan.points.len(),
        "faces": scan.triangles.len(),
        "is_mesh": scan.is_mesh(),
        "bbox_min": [lo.x, lo.y, lo.z],
        "bbox_max": [hi.x, hi.y, hi.z],
        "extent_m": extent,
        "scale": scan.scale,
        "units_guess": scan.units_guess,
        "suggested_scale": suggested.metres_per_unit(),
        "normals": scan.normals.is_some(),
        "colors": scan.colors.is_some(),
        "warning": warning,
    });
    Report { human, json }
}
