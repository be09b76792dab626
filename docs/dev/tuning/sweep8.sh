#!/bin/bash
# usage: sweep8.sh TAG [VX] [CONFIG_DIR]   -> /tmp/sweep_TAG.txt (8 shifts 0..0.35 s, 2 in parallel)
export BRUCE_CONFIG_DIR=${3:-$BRUCE_CONFIG_DIR}
VX=${2:-0.3}
cd /work/main
printf "0.0\n0.05\n0.1\n0.15\n0.2\n0.25\n0.3\n0.35\n" | xargs -P${P:-2} -I{} timeout 900 python /work/notes/tuning/push8.py {} $VX 2>&1 | grep shift | sort > /tmp/sweep_$1.txt
echo "$(grep -c 'fell False' /tmp/sweep_$1.txt)/8 survived" >> /tmp/sweep_$1.txt
