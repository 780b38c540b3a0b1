#!/bin/sh
# Build the semgpbd Sunrise server (no Maven, no Sunrise Workbench needed):
#   1. the protocol layer and the simulated robot          -> $OUT/classes (runnable)
#   2. the RoboticsAPI stub (signatures only, see stubs/)   -> $OUT/stubs
#   3. the real LBR robot and the Sunrise application,
#      compiled against the stub (a compile check)          -> $OUT/kuka
# Usage: ./build.sh [OUT]   (default OUT=build, ignored by git)
# Run the simulated server: java -cp build/classes org.semgpbd.sunrise.sim.SimMain --port 30001
set -eu
cd "$(dirname "$0")"
OUT=${1:-build}
if ! command -v javac >/dev/null 2>&1; then
    echo "build.sh: javac not found (install a JDK, 8 or newer, e.g. Debian openjdk-17-jdk-headless)" >&2
    exit 127
fi
# Java 8 language level: the Sunrise controller's JRE is no newer ([verify] on your Sunrise.OS)
JAVAC="javac -encoding UTF-8 --release 8 -Xlint:all -Werror"
rm -rf "$OUT"
mkdir -p "$OUT/classes" "$OUT/stubs" "$OUT/kuka"
$JAVAC -d "$OUT/classes" $(find src/main src/sim -name '*.java' | sort)
$JAVAC -d "$OUT/stubs" $(find stubs -name '*.java' | sort)
$JAVAC -cp "$OUT/classes:$OUT/stubs" -d "$OUT/kuka" $(find src/kuka -name '*.java' | sort)
echo "built $OUT/classes (protocol + simulated robot), $OUT/kuka (real robot, against the RoboticsAPI stub)"
