#!/usr/bin/env bash
# Clean release build time of a ten-line library client of nlls, with the default features
# (the CLI's dependencies) and without them. Usage: scripts/client_build.sh
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
WORK="$(mktemp -d)"
for variant in full lib; do
  dir="$WORK/client_$variant"
  mkdir -p "$dir/src"
  features=""
  [ "$variant" = lib ] && features=", default-features = false"
  cat > "$dir/Cargo.toml" <<TOML
[package]
name = "client_$variant"
version = "0.1.0"
edition = "2024"
[dependencies]
nlls = { path = "$ROOT"$features }
TOML
  cat > "$dir/src/main.rs" <<'RS'
use nlls::{Euclidean, EvalError, LevenbergMarquardt, Problem, Scalar, Solver};
struct Line(Euclidean);
impl Problem for Line {
    type Manifold = Euclidean;
    fn manifold(&self) -> &Euclidean { &self.0 }
    fn num_blocks(&self) -> usize { 3 }
    fn block_size(&self) -> usize { 1 }
    fn residual<D: Scalar>(&self, b: &[D], i: usize, r: &mut [D]) -> Result<(), EvalError> {
        r[0] = b[0] + b[1] * i as f64 - (1.0 + 2.0 * i as f64);
        Ok(())
    }
}
fn main() {
    let s = LevenbergMarquardt::default().solve(&Line(Euclidean::new(2)), &[0.0, 0.0]).unwrap();
    println!("{:?}", s.params);
}
RS
  start=$(date +%s.%N)
  (cd "$dir" && cargo build --release --quiet)
  end=$(date +%s.%N)
  crates=$(cd "$dir" && cargo tree --prefix none -e normal | sort -u | wc -l)
  echo "$variant: $(echo "$end - $start" | bc) s wall, $crates crates in the tree"
done
rm -rf "$WORK"
