#define _GNU_SOURCE
#include <dlfcn.h>
#include <math.h>
static long counts[16];
static const char *names[] = {"sin","cos","sincos","exp","log","pow","atan2","fmod","sqrt","tan","atan","cbrt","exp2","log2",0};
long tc_count(int i){return counts[i];}
const char* tc_name(int i){return names[i];}
void tc_reset(void){for(int i=0;i<16;i++)counts[i]=0;}
#define U(NAME,IDX) double NAME(double x){static double(*f)(double)=0; if(!f) f=(double(*)(double))dlsym(RTLD_NEXT,#NAME); counts[IDX]++; return f(x);}
#define B(NAME,IDX) double NAME(double x,double y){static double(*f)(double,double)=0; if(!f) f=(double(*)(double,double))dlsym(RTLD_NEXT,#NAME); counts[IDX]++; return f(x,y);}
U(sin,0) U(cos,1) U(exp,3) U(log,4) B(pow,5) B(atan2,6) B(fmod,7) U(sqrt,8) U(tan,9) U(atan,10) U(cbrt,11) U(exp2,12) U(log2,13)
void sincos(double x,double*s,double*c){static void(*f)(double,double*,double*)=0; if(!f) f=(void(*)(double,double*,double*))dlsym(RTLD_NEXT,"sincos"); counts[2]++; f(x,s,c);}
