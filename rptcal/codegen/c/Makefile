# The emulator step of an rptcal bundle (see README.md). Plain POSIX make.
#   make            librptcal_emulator.a and the example driver rptcal_example
#   make clean
# -std=c99 keeps GCC from fusing multiplies and adds (-ffp-contract=off), which the results'
# agreement with rptcal's Python step relies on; keep it (or -ffp-contract=off) in your flags.
CC = cc
AR = ar
CFLAGS = -std=c99 -O2 -Wall -Wextra -pedantic -ffp-contract=off
LDLIBS = -lm

LIB = librptcal_emulator.a
OBJS = rptcal_hydraulics.o rptcal_emulator.o rptcal_params.o
HEADERS = rptcal_emulator.h rptcal_config.h rptcal_layout.h rptcal_internal.h

all: $(LIB) rptcal_example

$(LIB): $(OBJS)
	$(AR) rcs $(LIB) $(OBJS)

rptcal_hydraulics.o: rptcal_hydraulics.c $(HEADERS)
	$(CC) $(CFLAGS) -c rptcal_hydraulics.c

rptcal_emulator.o: rptcal_emulator.c $(HEADERS)
	$(CC) $(CFLAGS) -c rptcal_emulator.c

rptcal_params.o: rptcal_params.c $(HEADERS)
	$(CC) $(CFLAGS) -c rptcal_params.c

rptcal_example: rptcal_example.c rptcal_emulator.h rptcal_config.h $(LIB)
	$(CC) $(CFLAGS) -o rptcal_example rptcal_example.c $(LIB) $(LDLIBS)

clean:
	rm -f $(OBJS) $(LIB) rptcal_example

.PHONY: all clean
