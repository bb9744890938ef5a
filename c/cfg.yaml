tune: {backup_dir: /tmp/review_tune/c}
link: {heartbeat_wait_s: 2}
