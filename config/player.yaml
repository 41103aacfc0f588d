# player: defaults of every parameter (docs/nodes.md, "player").
/**/player:
  ros__parameters:
    bag: bags/gerotor
    rate: 1.0
    start_offset_s: 0.0
    loop: false
    publish_clock: false
    topics: ['*']
    wait_for_subscribers: 0
