//! Examples that cannot rot: every command of README.md's shell blocks, and of the blocks of
//! docs/ marked `sh runnable`, runs on a fresh directory (with `examples/` beside it) and must
//! exit 0 and write the files its comment names after `→`. A renamed flag, a changed default
//! file name or a command that stops working fails here.

use std::path::{Path, PathBuf};

use crate::common::{bin, gpu, stderr};

/// A documented command: its words, the files it says it writes, where it was found.
struct Documented {
    args: Vec<String>,
    writes: Vec<String>,
    at: String,
}

/// The commands of the fenced blocks of `text` whose info string is `sh` (README) or
/// `sh runnable` (docs), `cargo` lines left out (the two fresh-machine commands: CI runs the
/// second, `cli::scan_without_grid_maps_the_default_example` the first).
fn commands(text: &str, file: &str, every_sh: bool) -> Vec<Documented> {
    let mut out = Vec::new();
    let mut inside = false;
    for (n, line) in text.lines().enumerate() {
        let t = line.trim_end();
        if let Some(info) = t.strip_prefix("```") {
            inside = !inside
                && match every_sh {
                    true => info == "sh",
                    false => info == "sh runnable",
                };
            continue;
        }
        if !inside || t.trim().is_empty() || t.trim_start().starts_with('#') {
            continue;
        }
        let (cmd, comment) = t.split_once('#').unwrap_or((t, ""));
        let words: Vec<String> = cmd.split_whitespace().map(str::to_string).collect();
        if words[0] == "cargo" {
            continue;
        }
        let at = format!("{file}:{}", n + 1);
        assert_eq!(words[0], "gyroscan", "{at}: a documented command this test cannot run");
        assert!(!cmd.contains(['"', '\'', '$', '|', '>']), "{at}: quoting or a shell construct");
        let writes = comment
            .split_once('→')
            .map(|(_, w)| w.split(',').map(|f| f.trim().to_string()).collect())
            .unwrap_or_default();
        out.push(Documented { args: words[1..].to_vec(), writes, at });
    }
    out
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Run `doc` in `dir`; false where it needs a GPU adapter and none exists (a skip, said).
fn run(doc: &Documented, dir: &Path, have_gpu: bool) -> bool {
    if doc.args[0] == "validate" && !have_gpu {
        eprintln!("{}: skipped, no GPU adapter for `gyroscan validate`", doc.at);
        return false;
    }
    let o = bin().current_dir(dir).args(&doc.args).output().unwrap();
    let err = stderr(&o);
    assert!(o.status.success(), "{}: gyroscan {} failed:\n{err}", doc.at, doc.args.join(" "));
    for f in &doc.writes {
        assert!(dir.join(f).is_file(), "{}: `{f}` was not written:\n{err}", doc.at);
    }
    true
}

#[test]
fn every_command_of_the_readme_and_the_guide_runs_as_written() {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let mut docs = commands(&readme, "README.md", true);
    // The tour: scan, boundary, plot, continue, trace, validate, bench.
    assert!(docs.len() >= 9, "{} commands in README.md's blocks", docs.len());
    for verb in ["scan", "boundary", "plot", "continue", "trace", "validate", "bench"] {
        assert!(docs.iter().any(|d| d.args[0] == verb), "README.md runs no `{verb}`");
    }
    let mut pages: Vec<PathBuf> = std::fs::read_dir(root().join("docs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "md"))
        .collect();
    pages.sort();
    for p in &pages {
        let name = format!("docs/{}", p.file_name().unwrap().to_string_lossy());
        docs.extend(commands(&std::fs::read_to_string(p).unwrap(), &name, false));
    }
    let have_gpu = gpu().is_some();
    // One directory per page, in page order, as a reader goes through it.
    let mut dirs: Vec<(String, tempfile::TempDir)> = Vec::new();
    let mut ran = 0;
    for d in &docs {
        let page = d.at.split(':').next().unwrap().to_string();
        if dirs.last().is_none_or(|(p, _)| *p != page) {
            let dir = tempfile::tempdir().unwrap();
            std::os::unix::fs::symlink(root().join("examples"), dir.path().join("examples"))
                .unwrap();
            dirs.push((page, dir));
        }
        ran += run(d, dirs.last().unwrap().1.path(), have_gpu) as usize;
    }
    eprintln!("{ran} of {} documented commands ran", docs.len());
}

/// GitHub's anchor of a heading: lower case, spaces to `-`, punctuation but `-` and `_` gone.
fn anchor(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter_map(|c| match c {
            ' ' => Some('-'),
            c if c.is_alphanumeric() || c == '-' || c == '_' => Some(c),
            _ => None,
        })
        .collect()
}

/// The anchors of the headings of markdown `text` (outside fenced blocks).
fn anchors(text: &str) -> Vec<String> {
    let mut inside = false;
    let mut out = Vec::new();
    for line in text.lines() {
        if line.starts_with("```") {
            inside = !inside;
        } else if !inside && line.starts_with('#') {
            out.push(anchor(line.trim_start_matches('#')));
        }
    }
    out
}

/// Every relative link of README.md and docs/ names a file that exists, and a heading of it
/// where it has `#anchor`; web links are not followed.
#[test]
fn every_link_of_the_readme_and_the_guide_resolves() {
    let mut pages = vec![root().join("README.md")];
    for e in std::fs::read_dir(root().join("docs")).unwrap() {
        pages.push(e.unwrap().path());
    }
    let mut checked = 0;
    for page in pages.iter().filter(|p| p.extension().is_some_and(|e| e == "md")) {
        let text = std::fs::read_to_string(page).unwrap();
        let dir = page.parent().unwrap();
        for (n, line) in text.lines().enumerate() {
            for part in line.split("](").skip(1) {
                let Some(target) = part.split(')').next() else { continue };
                if target.starts_with("http") || target.starts_with("mailto:") {
                    continue;
                }
                let at = format!("{}:{}", page.display(), n + 1);
                let (file, frag) = target.split_once('#').unwrap_or((target, ""));
                let path = if file.is_empty() { page.clone() } else { dir.join(file) };
                assert!(path.exists(), "{at}: `{target}` names no file");
                if !frag.is_empty() {
                    let t = std::fs::read_to_string(&path).unwrap();
                    assert!(anchors(&t).iter().any(|a| a == frag), "{at}: no heading `#{frag}`");
                }
                checked += 1;
            }
        }
    }
    assert!(checked >= 20, "only {checked} links found");
}

/// README's grid of a ring of one's own is the file it names, which the tour runs.
#[test]
fn the_readme_shows_the_example_grid_it_runs() {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let file = std::fs::read_to_string(root().join("examples/my_ring.toml")).unwrap();
    let block = readme.split("```toml\n").nth(1).and_then(|b| b.split("```").next()).unwrap();
    assert_eq!(block, file, "README's ```toml block differs from examples/my_ring.toml");
    gyroscan::grid::Grid::from_toml(&file).unwrap();
}

/// docs/cluster.md shows the Slurm scripts that tests/slurm/run.sh submits: each file of
/// examples/slurm/ is one of its ```bash blocks, whole.
#[test]
fn the_cluster_page_shows_the_slurm_scripts_the_slurm_test_submits() {
    let page = std::fs::read_to_string(root().join("docs/cluster.md")).unwrap();
    let blocks: Vec<&str> =
        page.split("```bash\n").skip(1).filter_map(|b| b.split("```").next()).collect();
    let mut shown = 0;
    for entry in std::fs::read_dir(root().join("examples/slurm")).unwrap() {
        let path = entry.unwrap().path();
        let file = std::fs::read_to_string(&path).unwrap();
        assert!(
            blocks.contains(&file.as_str()),
            "docs/cluster.md has no ```bash block equal to {}",
            path.display()
        );
        shown += 1;
    }
    assert_eq!(shown, 3, "examples/slurm/ should hold shards.sbatch, merge.sbatch, submit.sh");
    let test = std::fs::read_to_string(root().join("tests/slurm/run.sh")).unwrap();
    for script in ["submit.sh", "shards.sbatch", "merge.sbatch"] {
        assert!(test.contains(&format!("$SCRIPTS/{script}")), "run.sh does not submit {script}");
    }
}
