#!/bin/bash
# usage: batch.sh tag json
for sh in 0.0 0.05 0.1 0.15; do timeout 900 python /tmp/dbg4.py "$2" $sh; done > /tmp/batch_$1.txt 2>&1
