# The channels every search of the paper's method is scored over (sourced by the commands of the READMEs beside
# it): the clean channel, 10 % and 30 % Bernoulli loss, one tick (64 ms) of latency and the real E-puck with its
# board (`--scenario real_board`), each with the stimulus on at 30, 40 and 50 s for 20 s: 15 conditions.
CONDITIONS=()
for t in 30 40 50; do
  w="stimulus.t_on=$t,stimulus.t_off=$((t + 20))"
  CONDITIONS+=(--condition "clean-t$t:$w" --condition "loss10-t$t:channel.loss=0.1,$w"
               --condition "loss30-t$t:channel.loss=0.3,$w" --condition "lat1-t$t:channel.latency_ms=64,$w"
               --condition "board-t$t:scenario=real_board,$w")
done
