# Sourced by the test scripts that stop a run as a crash or a shut-down machine would.
#
# kill_on_line REGEX OUT LOG COMMAND...: runs the command in a process group of its own, stdout
# in OUT, and reads its stderr line by line (each line copied to LOG) through a FIFO; the moment a
# line matches REGEX the whole group gets SIGKILL. Reading the stream instead of polling the log
# leaves no window in which a fast machine finishes the run before the kill. Returns 0 when the
# command was killed that way; killed_rc is its exit status, killed_seen 1 when the line came.
kill_on_line() {
    local pat=$1 out=$2 log=$3 line pid
    shift 3
    rm -f "$log.fifo"
    : > "$log"
    mkfifo "$log.fifo"
    setsid "$@" > "$out" 2> "$log.fifo" &
    pid=$!
    killed_seen=0
    # a run that hangs without a line for 10 minutes is killed too
    while IFS= read -r -t 600 line; do
        printf '%s\n' "$line" >> "$log"
        if [ $killed_seen = 0 ] && [[ $line =~ $pat ]]; then
            killed_seen=1
            kill -9 -- -"$pid" 2> /dev/null
        fi
    done < "$log.fifo"
    [ $killed_seen = 1 ] || kill -9 -- -"$pid" 2> /dev/null
    wait "$pid" 2> /dev/null
    killed_rc=$?
    rm -f "$log.fifo"
    [ $killed_seen = 1 ] && [ $killed_rc -eq 137 ]
}
