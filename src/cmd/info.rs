//! `lintel info`: channels, message counts and time span of a recording
//! (an MCAP or sqlite3 file, or a rosbag2 folder of one or several files).

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;

#[derive(clap::Args)]
pub struct Args {
    /// MCAP or sqlite3 (`.db3`) file, or rosbag2 folder.
    pub file: PathBuf,
}

/// `YYYY-MM-DD hh:mm:ss.fff UTC` of nanoseconds since the Unix epoch.
fn utc(ns: u64) -> String {
    let secs = ns / 1_000_000_000;
    let millis = (ns % 1_000_000_000) / 1_000_000;
    let (days, rem) = (secs / 86_400, secs % 86_400);
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02} {:02}:{:02}:{:02}.{millis:03} UTC",
        rem / 3600,
        (rem / 60) % 60,
        rem % 60
    )
}

fn seconds(ns: u64) -> String {
    format!("{}.{:09}", ns / 1_000_000_000, ns % 1_000_000_000)
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    // A rosbag2 folder is described by its files, summed (a plain file of
    // another name is read as MCAP).
    let mut files = recordings::bag::resolve_bag(&args.file)?;
    if files.storage == recordings::bag::Storage::Other {
        files.storage = recordings::bag::Storage::Mcap;
    }
    let summary = recordings::bag::read_recording_summary(&files)
        .with_context(|| format!("reading {}", args.file.display()))?;
    let mut out = std::io::stdout().lock();
    writeln!(out, "file:      {}", args.file.display())?;
    if files.files.len() > 1 || files.storage == recordings::bag::Storage::Sqlite3 {
        let storage = match files.storage {
            recordings::bag::Storage::Sqlite3 => "sqlite3",
            _ => "mcap",
        };
        writeln!(out, "storage:   {storage}, {} file(s)", files.files.len())?;
    }
    writeln!(out, "messages:  {}", summary.message_count)?;
    match (summary.start_time_ns, summary.end_time_ns) {
        (Some(start), Some(end)) => {
            writeln!(out, "start:     {} s ({})", seconds(start), utc(start))?;
            writeln!(out, "end:       {} s ({})", seconds(end), utc(end))?;
            writeln!(
                out,
                "duration:  {:.3} s",
                summary.duration_ns() as f64 / 1e9
            )?;
        }
        _ => writeln!(out, "start/end: (no messages)")?,
    }
    writeln!(out, "channels:  {}", summary.channels.len())?;
    let header = [
        "topic",
        "schema",
        "schema encoding",
        "message encoding",
        "messages",
    ];
    let rows: Vec<[String; 5]> = summary
        .channels
        .iter()
        .map(|c| {
            [
                c.topic.clone(),
                if c.schema_name.is_empty() {
                    "-".into()
                } else {
                    c.schema_name.clone()
                },
                if c.schema_encoding.is_empty() {
                    "-".into()
                } else {
                    c.schema_encoding.clone()
                },
                c.message_encoding.clone(),
                c.message_count.to_string(),
            ]
        })
        .collect();
    let mut widths = header.map(str::len);
    for row in &rows {
        for (w, cell) in widths.iter_mut().zip(row) {
            *w = (*w).max(cell.chars().count());
        }
    }
    let line = |cells: [&str; 5]| {
        format!(
            "  {:<w0$}  {:<w1$}  {:<w2$}  {:<w3$}  {:>w4$}",
            cells[0],
            cells[1],
            cells[2],
            cells[3],
            cells[4],
            w0 = widths[0],
            w1 = widths[1],
            w2 = widths[2],
            w3 = widths[3],
            w4 = widths[4]
        )
    };
    writeln!(out, "{}", line(header))?;
    for row in &rows {
        writeln!(
            out,
            "{}",
            line([&row[0], &row[1], &row[2], &row[3], &row[4]])
        )?;
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    #[test]
    fn utc_dates() {
        assert_eq!(super::utc(0), "1970-01-01 00:00:00.000 UTC");
        assert_eq!(
            super::utc(1_071_078_718_462_310_000),
            "2003-12-10 17:51:58.462 UTC"
        );
        assert_eq!(
            super::utc(951_782_400_000_000_000),
            "2000-02-29 00:00:00.000 UTC"
        );
    }
}
