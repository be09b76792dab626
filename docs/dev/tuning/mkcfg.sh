#!/bin/bash
# usage: mkcfg.sh NAME  -> /tmp/cfg_NAME (copy of /tmp/snap/config); then edit it with sed
rm -rf /tmp/cfg_$1; cp -r /tmp/snap/config /tmp/cfg_$1; echo /tmp/cfg_$1
