//! A user's own illustrations of a landmark: observations (`illustrations = "FILE"` on a
//! vertex) or env states the bridge turns into observations (`illustration_states = "FILE"`),
//! read from a CSV, JSON-lines or NumPy `.npy` file, each checked against the observation size
//! and the landmark's region before a run starts.
//!
//! - `.csv`: one observation per row, comma-separated; lines starting with `#` are comments and
//!   a first row that is not all numbers is a header.
//! - `.jsonl`: one JSON array of numbers per line (blank lines skipped).
//! - `.npy`: a 2-D float64 or float32 array in C order, one observation per row.

use std::path::Path;

/// The largest illustrations file read, in bytes.
pub const MAX_FILE_BYTES: u64 = 256 << 20;

/// The most observations one file may hold.
pub const MAX_ROWS: usize = 1_000_000;

/// Why an illustrations file cannot be used.
#[derive(Debug, thiserror::Error)]
#[error("illustrations file {file}: {message}")]
pub struct GivenError {
    /// The file.
    pub file: String,
    /// What is wrong (and where in the file).
    pub message: String,
}

/// The rows in `path`, each of `dim` finite values (or, with `dim` None, as many as the first
/// row); the error names the file and the row.
pub fn load(path: &Path, dim: Option<usize>) -> Result<Vec<Vec<f64>>, GivenError> {
    let fail = |message: String| GivenError {
        file: path.display().to_string(),
        message,
    };
    let bytes =
        crate::diag::read_bounded(path, MAX_FILE_BYTES, "an illustrations file").map_err(fail)?;
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let rows = match ext.as_str() {
        "csv" => csv_rows(&bytes),
        "jsonl" => jsonl_rows(&bytes),
        "npy" => npy_rows(&bytes),
        _ => Err(format!(
            "unknown format `.{ext}`: give a .csv, .jsonl or .npy file"
        )),
    }
    .map_err(fail)?;
    if rows.is_empty() {
        return Err(fail("no observations in it".into()));
    }
    let (dim, what) = match dim {
        Some(d) => (d, "the env's observation has"),
        None => (rows[0].len(), "the first row has"),
    };
    for (i, r) in rows.iter().enumerate() {
        if r.len() != dim {
            return Err(fail(format!(
                "row {} has {} values; {what} {dim}",
                i + 1,
                r.len()
            )));
        }
        if let Some(j) = r.iter().position(|x| !x.is_finite()) {
            return Err(fail(format!(
                "row {} component {j} is {}, not a finite number",
                i + 1,
                r[j]
            )));
        }
    }
    Ok(rows)
}

fn too_many(n: usize) -> Result<(), String> {
    if n > MAX_ROWS {
        return Err(format!("more than {MAX_ROWS} observations"));
    }
    Ok(())
}

fn csv_rows(bytes: &[u8]) -> Result<Vec<Vec<f64>>, String> {
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(false)
        .comment(Some(b'#'))
        .flexible(true)
        .trim(csv::Trim::All)
        .from_reader(bytes);
    let mut rows = Vec::new();
    for (i, rec) in reader.records().enumerate() {
        let rec = rec.map_err(|e| format!("row {}: {e}", i + 1))?;
        let line = rec.position().map_or(i as u64 + 1, |p| p.line());
        let parsed: Result<Vec<f64>, _> = rec.iter().map(str::parse::<f64>).collect();
        match parsed {
            Ok(r) => rows.push(r),
            // A header: the first row only.
            Err(_) if i == 0 => {}
            Err(e) => {
                return Err(format!(
                    "line {line}: {e} (every row after a header is numbers)"
                ));
            }
        }
        too_many(rows.len())?;
    }
    Ok(rows)
}

fn jsonl_rows(bytes: &[u8]) -> Result<Vec<Vec<f64>>, String> {
    let text = std::str::from_utf8(bytes).map_err(|e| format!("not UTF-8 ({e})"))?;
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let r: Vec<f64> = serde_json::from_str(line)
            .map_err(|e| format!("line {}: {e} (each line is one array of numbers)", i + 1))?;
        rows.push(r);
        too_many(rows.len())?;
    }
    Ok(rows)
}

fn npy_rows(bytes: &[u8]) -> Result<Vec<Vec<f64>>, String> {
    let npy = npyz::NpyFile::new(bytes).map_err(|e| format!("not a .npy file ({e})"))?;
    let shape = npy.shape().to_vec();
    if npy.order() != npyz::Order::C {
        return Err("a Fortran-order array: save it in C order (numpy's default)".into());
    }
    let [n, d] = shape[..] else {
        return Err(format!(
            "an array of shape {shape:?}: give a 2-D array, one observation per row"
        ));
    };
    let (n, d) = (n as usize, d as usize);
    too_many(n)?;
    // The dtype as numpy writes it in the header (a Python literal: '<f8').
    let descr = npy.dtype().descr().trim_matches(['\'', '"']).to_string();
    let flat: Vec<f64> = match descr.trim_start_matches(['<', '|', '=']) {
        "f8" => npy.into_vec::<f64>().map_err(|e| e.to_string())?,
        "f4" => npy
            .into_vec::<f32>()
            .map_err(|e| e.to_string())?
            .into_iter()
            .map(f64::from)
            .collect(),
        _ => {
            return Err(format!(
                "dtype {descr}: give little-endian float64 or float32"
            ));
        }
    };
    if flat.len() != n * d {
        return Err(format!(
            "{} values where the shape says {}",
            flat.len(),
            n * d
        ));
    }
    Ok(flat.chunks(d.max(1)).map(<[f64]>::to_vec).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file(name: &str, bytes: &[u8]) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("ilg-given-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let p = d.join(name);
        std::fs::write(&p, bytes).unwrap();
        p
    }

    /// A version-1.0 .npy file of `shape` with dtype `descr` and little-endian `data`.
    fn npy(descr: &str, shape: &str, data: &[u8]) -> Vec<u8> {
        let mut header =
            format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
        while (10 + header.len() + 1) % 64 != 0 {
            header.push(' ');
        }
        header.push('\n');
        let mut b = b"\x93NUMPY\x01\x00".to_vec();
        b.extend_from_slice(&(header.len() as u16).to_le_bytes());
        b.extend_from_slice(header.as_bytes());
        b.extend_from_slice(data);
        b
    }

    #[test]
    fn the_three_formats_read_the_same_observations() {
        let want: Vec<Vec<f64>> = vec![vec![1.0, -0.5, 0.25], vec![0.0, 2.0, -3.5]];
        let csv = file(
            "a.csv",
            b"# two observations\ncos, sin, dtheta\n1, -0.5, 0.25\n0,2,-3.5\n",
        );
        let jsonl = file("a.jsonl", b"[1, -0.5, 0.25]\n\n[0.0, 2.0, -3.5]\n");
        let f8: Vec<u8> = want
            .iter()
            .flatten()
            .flat_map(|&x| x.to_le_bytes())
            .collect();
        let npy8 = file("a.npy", &npy("<f8", "(2, 3)", &f8));
        let f4: Vec<u8> = (want.iter().flatten())
            .flat_map(|&x| (x as f32).to_le_bytes())
            .collect();
        let npy4 = file("b.NPY", &npy("<f4", "(2, 3)", &f4));
        for p in [csv, jsonl, npy8, npy4] {
            assert_eq!(load(&p, Some(3)).unwrap(), want, "{}", p.display());
            assert_eq!(load(&p, None).unwrap(), want, "{}", p.display());
        }
    }

    #[test]
    fn bad_files_are_errors_naming_the_file_and_the_row() {
        let cases: [(&str, &[u8], &[&str]); 8] = [
            (
                "ragged.csv",
                b"1,2,3\n4,5\n",
                &["row 2 has 2 values", "has 3"],
            ),
            ("words.csv", b"a,b,c\n1,2,3\nx,2,3\n", &["line 3"]),
            ("nan.jsonl", b"[1, 2, 3]\n[1, NaN, 3]\n", &["line 2"]),
            (
                "inf.csv",
                b"1,2,3\n1,inf,3\n",
                &["row 2 component 1", "finite"],
            ),
            ("empty.jsonl", b"\n\n", &["no observations"]),
            (
                "cube.npy",
                &npy("<f8", "(1, 1, 3)", &[0; 24]),
                &["shape [1, 1, 3]", "2-D"],
            ),
            ("ints.npy", &npy("<i8", "(1, 3)", &[0; 24]), &["dtype <i8"]),
            ("obs.txt", b"1,2,3\n", &["unknown format `.txt`"]),
        ];
        for (name, bytes, wants) in cases {
            let p = file(name, bytes);
            let e = load(&p, Some(3)).unwrap_err().to_string();
            assert!(e.contains(name), "{e}");
            for w in wants {
                assert!(e.contains(w), "{name}: {e}");
            }
        }
        let e = load(&file("short.csv", b"1,2,3\n4,5\n"), None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("row 2 has 2 values; the first row has 3"), "{e}");
        let e = load(Path::new("/no/such/obs.csv"), Some(3))
            .unwrap_err()
            .to_string();
        assert!(e.contains("/no/such/obs.csv"), "{e}");
        let e = load(&std::env::temp_dir(), Some(3))
            .unwrap_err()
            .to_string();
        assert!(e.contains("not a regular file"), "{e}");
    }
}
