name: Pusher-v5
