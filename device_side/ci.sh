#!/usr/bin/env bash
# CI for the device-side programs (called by .ci/run before pytest):
#   1. install the toolchains if missing (Debian packages, quietly; never fails the run);
#   2. build and unit-test the coin-bracelet firmware for the host (gcc -Wall -Wextra -Werror);
#   3. cross-build the ATmega328P image (avr-gcc) and report its flash/RAM use (avr-size);
#   4. build the simavr runner, the Hi5 bridge (mcs) and its vendor binding against the SDK stub.
# pytest then runs the backends' HIL tests against these programs (tests/hil/test_coin*.py,
# tests/hil/test_hi5*.py). Prints "device_side: tools complete" when everything was there, so
# .ci/run can make those tests refuse to skip.
set -uo pipefail
cd "$(dirname "$0")"
t0=$(date +%s)
fail=0

need=()
command -v avr-gcc >/dev/null || need+=(gcc-avr binutils-avr)
[ -f /usr/lib/avr/include/avr/io.h ] || need+=(avr-libc)
command -v simavr >/dev/null || need+=(simavr)
[ -f /usr/include/simavr/parts/uart_pty.h ] || need+=(libsimavr-dev)
command -v mcs >/dev/null || need+=(mono-mcs)
command -v mono >/dev/null || need+=(mono-runtime)
if [ ${#need[@]} -gt 0 ]; then
    sudo=""
    [ "$(id -u)" = 0 ] || { command -v sudo >/dev/null && sudo -n true 2>/dev/null && sudo="sudo -n"; }
    if command -v apt-get >/dev/null && { [ "$(id -u)" = 0 ] || [ -n "$sudo" ]; }; then
        echo "device_side: installing ${need[*]} (apt-get)"
        log=$(mktemp)
        if ! DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${need[@]}" >"$log" 2>&1; then
            $sudo apt-get update -qq >>"$log" 2>&1
            DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${need[@]}" >>"$log" 2>&1 \
                || echo "device_side: apt-get could not install ${need[*]} (last lines: $(tail -n 2 "$log" | tr '\n' ' '))"
        fi
        rm -f "$log"
    else
        echo "device_side: apt-get unavailable (or not root): cannot install ${need[*]}; the steps and tests that need them are skipped"
    fi
fi

echo "device_side: coin-bracelet firmware, host build and C unit test"
make -s -C coin_bracelet host test || fail=1

if command -v avr-gcc >/dev/null && [ -f /usr/lib/avr/include/avr/io.h ]; then
    echo "device_side: coin-bracelet firmware, ATmega328P image"
    rm -f coin_bracelet/build/avr/coin_bracelet.elf
    make -s -C coin_bracelet avr | grep -E "Device|Program|Data" || fail=1
else
    echo "device_side: SKIPPED the ATmega328P build (no avr-gcc/avr-libc)"
fi
if [ -f /usr/include/simavr/parts/uart_pty.h ]; then
    make -s -C coin_bracelet simavr || fail=1
else
    echo "device_side: SKIPPED the simavr runner (no libsimavr-dev)"
fi
if command -v mcs >/dev/null && command -v mono >/dev/null; then
    echo "device_side: Hi5 bridge (C#) and its vendor binding against the SDK stub"
    rm -rf hi5_bridge/build  # a failed compile must not leave an old exe behind
    make -s -C hi5_bridge all vendor-check 2>&1 | grep -v '^$' || true
    [ -f hi5_bridge/build/hi5-bridge.exe ] && [ -f hi5_bridge/build/stub/hi5-bridge-sdk-stub.exe ] || fail=1
else
    echo "device_side: SKIPPED the Hi5 bridge build (no mcs/mono)"
fi

if command -v avr-gcc >/dev/null && [ -f /usr/include/simavr/parts/uart_pty.h ] && command -v mono >/dev/null \
        && command -v mcs >/dev/null; then
    echo "device_side: tools complete"
fi
echo "device_side: done in $(( $(date +%s) - t0 )) s"
exit $fail
