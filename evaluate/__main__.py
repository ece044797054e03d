from evaluate.demo import main

main()
