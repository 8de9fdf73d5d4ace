#!/bin/sh
# Print an image's flash and RAM use and fail above the budget.
#   tools/size_budget.sh firmware.elf FLASH_BUDGET_BYTES RAM_BUDGET_BYTES
set -eu
elf=$1 flash_budget=$2 ram_budget=$3
arm-none-eabi-size -A -d "$elf" | awk -v elf="$elf" -v fb="$flash_budget" -v rb="$ram_budget" '
    $1 == ".isr_vector" || $1 == ".text" || $1 == ".ARM.exidx" { flash += $2 }
    $1 == ".data" { flash += $2; ram += $2 }
    $1 == ".bss" || $1 == ".heap" || $1 == ".stack" { ram += $2 }
    END {
        printf "%s: flash %d B (budget %d), RAM %d B incl. stack (budget %d)\n", elf, flash, fb, ram, rb
        if (flash > fb || ram > rb) { print "size budget exceeded" > "/dev/stderr"; exit 1 }
    }'
