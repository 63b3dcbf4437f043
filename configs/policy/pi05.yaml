# pi0.5 with rank-16 LoRA on the PaliGemma language module and rank-32 on the
# action expert (paper, Sec. IV).  Placeholder until the train stage lands.
name: pi05
lora_rank_language: 16
lora_rank_action_expert: 32
